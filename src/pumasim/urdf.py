"""URDF export of a model (the same chain the kernels use, frozen joints merged).

The root link ``base`` is the base frame of ``fk``; gravity is ``robot.gravity_vector`` in it
(URDF has no gravity field: set it in the consumer, e.g. ``pin_model.gravity.linear``).
URDF has no motor-inertia field either: the joints' motor inertias are written as
``<!-- armature ... -->`` comments and as ``robot.armature``; set Pinocchio's
``model.armature`` from it.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["to_urdf", "rpy_from_matrix"]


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


def _origin(T):
    xyz = " ".join(repr(float(v)) for v in T[:3, 3])
    rpy = " ".join(repr(float(v)) for v in rpy_from_matrix(T[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def to_urdf(robot, name=None) -> str:
    """URDF of ``robot``: links base, link1..linkn, tool frame E (fixed joint ``tool``)."""
    md = robot.model
    name = name or md.name
    out = ['<?xml version="1.0"?>',
           f'<!-- pumasim model {md.name}: modified-DH chain exported by pumasim; gravity in '
           f'the base frame = {md.gravity.tolist()} m/s^2 -->',
           f'<robot name="{name}">', '  <link name="base"/>']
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
                f'effort="{float(md.tau_max[j])!r}" velocity="{float(md.dq_max[j])!r}"/>',
                f'    <dynamics damping="{float(md.viscous[j])!r}" '
                f'friction="{float(md.coulomb[j])!r}"/>',
                '  </joint>']
        parent = child
    out += ['  <link name="E"/>', '  <joint name="tool" type="fixed">',
            f'    <parent link="{parent}"/>', '    <child link="E"/>',
            f'    {_origin(md.tool)}', '  </joint>', '</robot>', '']
    return "\n".join(out)
