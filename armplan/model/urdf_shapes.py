"""Collision shapes as URDF ``<visual>`` and ``<collision>`` elements (standard URDF only:
a capsule is written as a cylinder and two spheres, which is the same solid), and the held
object as a fixed payload link at a tool frame."""

from __future__ import annotations

import numpy as np

from armplan.model.shapes import Shape


def _f(x: float) -> str:
    return format(float(x) + 0.0, ".17g")


def _origin(T: np.ndarray) -> str:
    from armplan.model.urdf import matrix_to_rpy  # cycle: armplan.model.urdf imports this module

    r, p, y = matrix_to_rpy(T[:3, :3])
    x = T[:3, 3]
    return (f'<origin xyz="{_f(x[0])} {_f(x[1])} {_f(x[2])}" '
            f'rpy="{_f(r)} {_f(p)} {_f(y)}"/>')


def _pieces(shape: Shape) -> list[tuple[str, np.ndarray, str]]:
    """(element name, placement in the link frame, geometry XML) of a shape's primitives."""
    T = shape.placement
    if shape.kind == "box":
        sx, sy, sz = shape.size
        return [(shape.name, T, f'<box size="{_f(sx)} {_f(sy)} {_f(sz)}"/>')]
    if shape.kind == "sphere":
        return [(shape.name, T, f'<sphere radius="{_f(shape.radius)}"/>')]
    if shape.kind == "cylinder":
        return [(shape.name, T, f'<cylinder radius="{_f(shape.radius)}" '
                               f'length="{_f(shape.length)}"/>')]
    if shape.kind == "capsule":
        out = []
        if shape.length > 0:
            out.append((shape.name, T, f'<cylinder radius="{_f(shape.radius)}" '
                                       f'length="{_f(shape.length)}"/>'))
        for k, z in enumerate((-0.5, 0.5)):
            Tc = T.copy()
            Tc[:3, 3] = T[:3, 3] + T[:3, 2] * z * shape.length
            out.append((f"{shape.name}_cap{k}", Tc, f'<sphere radius="{_f(shape.radius)}"/>'))
        return out
    return []  # a half-space has no URDF primitive (the floor: the simulator's ground plane)


def geometry_xml(shapes: list[Shape]) -> str:
    """``<visual>`` and ``<collision>`` elements of ``shapes`` (all on one link)."""
    out = []
    for s in shapes:
        for name, T, geo in _pieces(s):
            o = _origin(T)
            out.append(f'<visual name="{name}">{o}<geometry>{geo}</geometry>'
                       f'<material name="armplan_shape"><color rgba="0.6 0.65 0.75 0.6"/>'
                       f'</material></visual>')
            out.append(f'<collision name="{name}">{o}<geometry>{geo}</geometry></collision>')
    return "".join(out)


def payload_link(tool: str, mass: float, held: list[Shape]) -> str:
    """A link ``<tool>_payload`` fixed at the tool frame: the payload's point mass (kg) at the
    tool origin and the held object's shapes."""
    name = f"{tool}_payload"
    z = "0"
    inertial = (f'<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{_f(mass)}"/>'
                f'<inertia ixx="{z}" ixy="{z}" ixz="{z}" iyy="{z}" iyz="{z}" izz="{z}"/>'
                '</inertial>')
    return (f'  <link name="{name}">{inertial}{geometry_xml(held)}</link>\n'
            f'  <joint name="{name}_joint" type="fixed"><parent link="{tool}"/>'
            f'<child link="{name}"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>')
