"""Compile (into numba's on-disk cache) the servo loop in a second process.

The first run on a fresh machine spends most of its time compiling; ``pumasim report`` starts
this process at once so that the servo loop compiles on the second core while the report's
kinematics sections compile and draw on the first. With a warm cache it only loads and exits.
"""
from __future__ import annotations

import subprocess
import sys


def start():
    """Start the warm-up process; returns it (or None if it could not start)."""
    try:
        return subprocess.Popen([sys.executable, "-m", "pumasim._warm"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def finish(proc, timeout=300):
    """Wait for the warm-up process (its failure only means we compile here)."""
    if proc is None:
        return
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()


def main():
    from .sim import Simulator
    sim = Simulator("puma3")
    sim.set_mode("proj2")
    sim.run_ticks(2)


if __name__ == "__main__":
    main()
