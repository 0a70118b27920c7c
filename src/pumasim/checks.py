"""The checks every front end shares: the input errors and the validation of arrays and scalars.

A small module of its own so that the modules that need them (robot, ik, settings, ...) import
it without importing each other; :mod:`pumasim.robot` re-exports the errors
(``from pumasim.robot import InputError`` keeps working).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["InputError", "InputTypeError", "check_vec", "as_float", "nonneg", "short_repr",
           "VALUE_MAX", "unwrap_scalar", "unknown_keys"]

VALUE_MAX = 1e100       # |entry| of a checked array: past it, products of three overflow
#                         float64 (joint rates of 1e154 gave NaN torques without an error)


class InputError(ValueError):
    """A bad argument (shape, NaN, range); the message names the value and what is accepted."""


class InputTypeError(InputError, TypeError):
    """An argument of the wrong type (a string, a complex number, an object)."""


# their documented home (``pumasim.robot.InputError``, ``pumasim.InputError``): the name that
# tracebacks and doctests show, as before this module existed
InputError.__module__ = InputTypeError.__module__ = "pumasim.robot"


def unwrap_scalar(value):
    """The number in a 0-d numeric array (np.array(0.5): what NumPy reductions and indexing
    hand back), else ``value`` itself, for the checks of scalars."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        return value.item()
    return value


def unknown_keys(table, accepted):
    """The keys of ``table`` outside ``accepted``, in table order, each with the nearest
    accepted name (None if none is near): for the files whose typos would be ignored."""
    import difflib
    accepted = list(accepted)
    return [(k, next(iter(difflib.get_close_matches(k, accepted, 1)), None))
            for k in table if k not in accepted]


def short_repr(value):
    r = repr(value)
    return r if len(r) <= 80 else r[:77] + "..."


def as_float(name, value):
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):        # ragged lists and the like
        raise InputTypeError(f"{name} must be a numeric array (real numbers), got "
                             f"{short_repr(value)}") from None
    if raw.dtype.kind not in "iuf":
        what = {"U": "strings", "S": "bytes", "c": "complex numbers", "b": "booleans",
                "O": "objects"}.get(raw.dtype.kind, f"{raw.dtype}")
        raise InputTypeError(f"{name} must be numeric (real numbers), got {what}: "
                             f"{short_repr(value)}")
    return raw.astype(float, copy=False)


def nonneg(name, value):
    """A finite real scalar >= 0."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"{name} must be a real number >= 0, got {short_repr(value)}")
    v = float(value)
    if not (math.isfinite(v) and v >= 0):
        raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


def check_vec(name, value, n, *, batch=True, finite=True):
    """Validate an array whose last axis has length n; returns (flat (N, n), batch shape)."""
    a = as_float(name, value)
    if a.ndim == 0 or a.shape[-1] != n or (not batch and a.ndim != 1):
        want = f"(..., {n})" if batch else f"({n},)"
        raise InputError(f"{name} must have shape {want}, got shape {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise InputError(f"{name} must be finite; {name}[{', '.join(map(str, bad))}] is "
                         f"{a[bad]}")
    if finite and not np.all(np.abs(a) <= VALUE_MAX):
        bad = tuple(int(i) for i in np.argwhere(~(np.abs(a) <= VALUE_MAX))[0])
        raise InputError(f"{name} must be within +-{VALUE_MAX:g}; "
                         f"{name}[{', '.join(map(str, bad))}] is {a[bad]}")
    return np.ascontiguousarray(a.reshape(-1, n)), a.shape[:-1]
