import numpy as np

ROBOTS = ["rrr", "puma1", "puma3", "puma4", "puma560"]


def random_q(robot, rng, N):
    lo = np.maximum(robot.q_min, -np.pi)
    hi = np.minimum(robot.q_max, np.pi)
    return rng.uniform(lo, hi, size=(N, robot.dof))
