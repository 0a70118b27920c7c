"""URDF export of a model (the same chain the kernels use, frozen joints merged).

The link ``base`` is the base frame of ``fk``. URDF has no gravity field: its consumers
(Pinocchio, ROS, Gazebo, MuJoCo, Drake) take gravity along -z of the root. A model whose
gravity is along -z of its base (the Puma) has ``base`` as its root; any other (``rrr``
and planar arms with y up: gravity -y) gets a root link ``world`` and a fixed joint
``world_to_base`` that turns its gravity to -z, so that those tools compute pumasim's
torques as they are (``z_up=False``: ``base`` as the root whatever the gravity; then set
``robot.gravity_vector`` in the consumer, e.g. ``pin_model.gravity.linear``).
URDF has no motor-inertia field either: the joints' motor inertias are written as
``<!-- armature ... -->`` comments and as ``robot.armature``; set Pinocchio's
``model.armature`` from it. A joint without a torque limit (tau_max = inf, as in a .prm)
gets ``effort="1e9"`` (URDF needs a number; "inf" is refused by urdfdom and Pinocchio).
"""
from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from . import orientation as ori

__all__ = ["to_urdf", "rpy_from_matrix", "down_rotation"]

NO_EFFORT_LIMIT = 1e9          # N m: the effort of a joint without a torque limit


def down_rotation(g):
    """The rotation R that turns the gravity vector g (base frame) to -z: R g = (0, 0, -|g|)
    (identity for g along -z, or no gravity).

    >>> down_rotation([0.0, -9.81, 0.0]) @ [0.0, -9.81, 0.0]
    array([ 0.  ,  0.  , -9.81])
    """
    g = np.asarray(g, float)
    n = np.linalg.norm(g)
    if n == 0:
        return np.eye(3)
    u, v = g / n, np.array([0.0, 0.0, -1.0])
    c = float(u @ v)
    if c > 1 - 1e-12:
        return np.eye(3)
    if c < -1 + 1e-12:                     # gravity +z: half a turn about x
        return np.diag([1.0, -1.0, -1.0])
    w = np.cross(u, v)                     # the turn: about u x v, by the angle between
    s = np.linalg.norm(w)
    R = ori.quaternion_to_matrix(ori.to_quaternion("axis_angle", w / s * math.atan2(s, c)))
    return np.where(np.abs(R) < 1e-15, 0.0, R)


def rpy_from_matrix(R):
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix.

    >>> [round(abs(float(v)), 6) for v in rpy_from_matrix(np.diag([1.0, -1.0, -1.0]))]
    [3.141593, 0.0, 0.0]
    """
    R = np.asarray(R, float)
    sp = -R[2, 0]
    if abs(sp) < 1 - 1e-12:
        pitch = math.asin(max(-1.0, min(1.0, sp)))
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:                       # gimbal lock: put everything into yaw
        pitch = math.copysign(math.pi / 2, sp)
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, yaw])


def _effort(tau_max):
    return repr(float(tau_max)) if math.isfinite(tau_max) else f"{NO_EFFORT_LIMIT:g}"


def _origin(T):
    xyz = " ".join(repr(float(v)) for v in T[:3, 3])
    rpy = " ".join(repr(float(v)) for v in rpy_from_matrix(T[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def to_urdf(robot, name=None, z_up=True) -> str:
    """URDF of ``robot``: links base, link1..linkn, tool frame E (fixed joint ``tool``);
    ``z_up``: a root ``world`` whose -z is the gravity, when the base's is not (see the
    module's docstring)."""
    md = robot.model
    name = md.name if name is None else str(name)
    R = down_rotation(md.gravity) if z_up else np.eye(3)
    comment = f"pumasim model {md.name}".replace("--", "- -")     # (no "--" in a comment)
    g = float(np.linalg.norm(md.gravity))
    # (URDF has no gravity: its consumers take 9.81 m/s^2, so another magnitude is said)
    other = "" if abs(g - 9.81) < 1e-9 else \
        (f"; URDF has no gravity field and its consumers take 9.81 m/s^2: set theirs to "
         f"{g!r} m/s^2 (Pinocchio: model.gravity.linear)")
    out = ['<?xml version="1.0"?>',
           f'<!-- {comment}: modified-DH chain exported by pumasim; gravity in the base '
           f'frame = {md.gravity.tolist()} m/s^2{other} -->',
           f'<robot name={quoteattr(name)}>']
    if not np.array_equal(R, np.eye(3)):
        T = np.eye(4)
        T[:3, :3] = R
        out += ['  <!-- world: gravity along -z (the base frame turned by world_to_base) -->',
                '  <link name="world"/>', '  <joint name="world_to_base" type="fixed">',
                '    <parent link="world"/>', '    <child link="base"/>', f'    {_origin(T)}',
                '  </joint>']
    out += ['  <link name="base"/>']
    parent = "base"
    for j in range(md.dof):
        child = f"link{j + 1}"
        I = md.inertia[j]
        c = " ".join(repr(float(v)) for v in md.com[j])
        out += [f'  <link name="{child}">',
                '    <inertial>',
                f'      <origin xyz="{c}" rpy="0 0 0"/>',
                f'      <mass value="{float(md.mass[j])!r}"/>',
                f'      <inertia ixx="{float(I[0, 0])!r}" ixy="{float(I[0, 1])!r}" ixz="{float(I[0, 2])!r}" '
                f'iyy="{float(I[1, 1])!r}" iyz="{float(I[1, 2])!r}" izz="{float(I[2, 2])!r}"/>',
                '    </inertial>', '  </link>',
                f'  <!-- armature (motor inertia) of joint{j + 1}: {float(md.armature[j])!r} -->',
                f'  <joint name="joint{j + 1}" type="revolute">',
                f'    <parent link="{parent}"/>', f'    <child link="{child}"/>',
                f'    {_origin(md.placement[j])}', '    <axis xyz="0 0 1"/>',
                f'    <limit lower="{float(md.q_min[j])!r}" upper="{float(md.q_max[j])!r}" '
                f'effort="{_effort(md.tau_max[j])}" velocity="{float(md.dq_max[j])!r}"/>',
                f'    <dynamics damping="{float(md.viscous[j])!r}" '
                f'friction="{float(md.coulomb[j])!r}"/>',
                '  </joint>']
        parent = child
    out += ['  <link name="E"/>', '  <joint name="tool" type="fixed">',
            f'    <parent link="{parent}"/>', '    <child link="E"/>',
            f'    {_origin(md.tool)}', '  </joint>', '</robot>', '']
    return "\n".join(out)
