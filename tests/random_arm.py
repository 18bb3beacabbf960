"""Random fixed-base arms for the bounds tests: random axes, continuous joints, a fixed flange."""

from __future__ import annotations

import numpy as np


def _vector(values: np.ndarray, digits: int = 4) -> str:
    return " ".join(f"{x:.{digits}f}" for x in values)


def _joint(i: int, parent: str, kind: str, rng: np.random.Generator) -> str:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    xyz, rpy = rng.uniform(-0.3, 0.3, 3), rng.uniform(-np.pi, np.pi, 3)
    if kind == "revolute":
        lower, upper = sorted(rng.uniform(-3.0, 3.0, 2))
        limit = f'<limit lower="{lower:.4f}" upper="{upper:.4f}" effort="50" velocity="2"/>'
    else:
        limit = '<limit effort="50" velocity="2"/>'
    return (
        f'<joint name="j{i}" type="{kind}"><parent link="{parent}"/><child link="l{i}"/>'
        f'<origin xyz="{_vector(xyz)}" rpy="{_vector(rpy)}"/><axis xyz="{_vector(axis)}"/>'
        f"{limit}</joint>"
    )


def _link(name: str, rng: np.random.Generator) -> str:
    mass, com = rng.uniform(0.2, 3.0), rng.uniform(-0.2, 0.2, 3)
    a = rng.normal(size=(3, 3))
    inertia = a @ a.T * 0.01 + np.eye(3) * 1e-3
    entries = " ".join(
        f'{key}="{inertia[i, j]:.6f}"'
        for key, (i, j) in {
            "ixx": (0, 0),
            "ixy": (0, 1),
            "ixz": (0, 2),
            "iyy": (1, 1),
            "iyz": (1, 2),
            "izz": (2, 2),
        }.items()
    )
    return (
        f'<link name="{name}"><inertial><origin xyz="{_vector(com)}"/>'
        f'<mass value="{mass:.4f}"/><inertia {entries}/></inertial></link>'
    )


def random_arm_urdf(seed: int, joints: int = 6, continuous: tuple[int, ...] = (1, 4)) -> str:
    """A serial arm of ``joints`` joints (those in ``continuous`` continuous), seeded."""
    rng = np.random.default_rng(seed)
    parts = ['<?xml version="1.0"?>', f'<robot name="random{seed}">', '<link name="base"/>']
    parent = "base"
    for i in range(joints):
        kind = "continuous" if i in continuous else "revolute"
        parts += [_joint(i + 1, parent, kind, rng), _link(f"l{i + 1}", rng)]
        parent = f"l{i + 1}"
    parts += [
        f'<joint name="flange" type="fixed"><parent link="{parent}"/><child link="tool"/>'
        '<origin xyz="0 0 0.1"/></joint>',
        '<link name="tool"><inertial><mass value="0.3"/>'
        '<inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>',
        "</robot>",
    ]
    return "\n".join(parts)
