"""URDF generation from the DH description (loaded by both Pinocchio and PyBullet).

Each DH row becomes a URDF joint whose origin is ``RotX(alpha) TransX(a) TransZ(d) RotZ(theta)``
(TransZ commutes with the joint's RotZ) and whose axis is z, so the URDF link frames *are* the
DH frames. Numbers are written with 17 significant digits (12 already costs ~1e-11 in FK).
Every link has an explicit ``<inertial>`` block (PyBullet gives a missing one 1 kg).
"""

from __future__ import annotations

import math

import numpy as np

from armplan.model.robot import DHRow, Inertial, Robot, rot_x, rot_z, trans

BASE_LINK = "base_link"


def _f(x: float) -> str:
    return format(float(x) + 0.0, ".17g")


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    sp = -R[2, 0]
    cp = math.hypot(R[0, 0], R[1, 0])
    if cp > 1e-12:
        # atan2, not asin(sp): asin loses digits near +-90 deg (1e-14 at 0.1 deg from it)
        pitch = math.atan2(sp, cp)
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        pitch = math.copysign(math.pi / 2, sp)
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _origin(T: np.ndarray) -> str:
    r, p, y = matrix_to_rpy(T[:3, :3])
    x = T[:3, 3]
    return (f'<origin xyz="{_f(x[0])} {_f(x[1])} {_f(x[2])}" '
            f'rpy="{_f(r)} {_f(p)} {_f(y)}"/>')


def _inertial(link: Inertial | None, extra_mass: float = 0.0) -> str:
    if link is None:
        return ('<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/>'
                '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>')
    I = link.inertia_matrix
    c = link.com
    return (f'<inertial><origin xyz="{_f(c[0])} {_f(c[1])} {_f(c[2])}" rpy="0 0 0"/>'
            f'<mass value="{_f(link.mass)}"/>'
            f'<inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
            f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/></inertial>')


def row_origin(row: DHRow) -> np.ndarray:
    """Joint origin of a DH row (the row's transform at q = 0)."""
    return rot_x(row.alpha) @ trans(row.a, 0, 0) @ trans(0, 0, row.d) @ rot_z(row.theta)


def link_name(row: DHRow) -> str:
    return f"{row.name}_link"


def _x(name: str) -> str:
    """``name`` escaped for an XML attribute in double quotes (robot files refuse such
    characters in names; a Robot built in code may still hold them)."""
    # xml.sax.saxutils.escape's replacements, in its order (importing it imports urllib,
    # http and ssl: ~0.1 s)
    return (name.replace("&", "&amp;").replace(">", "&gt;").replace("<", "&lt;")
            .replace('"', "&quot;").replace("'", "&apos;"))


def scaled(link: Inertial | None, scale: float = 1.0, add_mass: float = 0.0,
           add_at: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Inertial | None:
    """A link's inertia with its mass scaled and an optional point mass added (payload)."""
    if link is None and add_mass == 0.0:
        return None
    base = link or Inertial(0.0, (0.0, 0.0, 0.0), ((0.0,) * 3,) * 3)
    m1 = base.mass * scale
    c1 = np.array(base.com)
    I1 = base.inertia_matrix * scale
    m = m1 + add_mass
    if m <= 0:
        return Inertial(0.0, (0.0, 0.0, 0.0), ((0.0,) * 3,) * 3)
    p = np.array(add_at, dtype=float)
    c = (m1 * c1 + add_mass * p) / m
    def shift(mass: float, r: np.ndarray) -> np.ndarray:
        return mass * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    I = I1 + shift(m1, c1 - c) + shift(add_mass, p - c)
    return Inertial(m, tuple(c), tuple(map(tuple, I)), base.source)


def robot_urdf(robot: Robot, *, mass_scale: dict[str, float] | None = None,
               payload: dict[str, float] | None = None, geometry: bool = False,
               payload_links: dict[str, float] | None = None, held=()) -> str:
    """The robot as a URDF string.

    ``mass_scale`` maps a link (row name or tool name) to a factor on its mass and inertia;
    ``payload`` maps a tool name to a point mass (kg) at the tool frame origin. Both are for
    simulating a plant that differs from the controller's model. ``geometry=True`` adds the
    robot's collision shapes as ``<visual>`` and ``<collision>`` elements;
    ``payload_links`` maps a tool name to a payload mass (kg) written as a fixed link
    ``<tool>_payload`` carrying the ``held`` shapes attached to that tool (instead of
    ``payload``'s mass merged into the tool link).
    """
    mass_scale = mass_scale or {}
    payload = payload or {}
    payload_links = payload_links or {}
    # cycle: urdf_shapes imports this module
    # cycle: urdf_shapes imports this module
    # cycle: urdf_shapes imports this module
    from armplan.model.urdf_shapes import geometry_xml, payload_link

    on: dict[str, list] = {}
    if geometry:
        for sh in robot.geometry.shapes:
            on.setdefault(sh.link, []).append(sh)
    geo = lambda link: geometry_xml(on.get(link, []))  # noqa: E731
    out = [f'<?xml version="1.0"?>\n<robot name="{_x(robot.name)}">',
           f'  <link name="{BASE_LINK}">{_inertial(None)}{geo(BASE_LINK)}</link>',
           f'  <link name="waist_base">{_inertial(None)}</link>',
           f'  <joint name="mount" type="fixed"><parent link="{BASE_LINK}"/>'
           f'<child link="waist_base"/>{_origin(robot.mount)}</joint>']
    last_link = {}
    for seg in robot.segments:
        parent = last_link[seg.parent] if seg.parent else "waist_base"
        for row in seg.rows:
            child = link_name(row)
            out.append(f'  <link name="{_x(child)}">'
                       f'{_inertial(scaled(row.link, mass_scale.get(row.name, 1.0)))}'
                       f'{geo(child)}</link>')
            if row.joint:
                lim = row.limits
                out.append(
                    f'  <joint name="{_x(row.name)}" type="revolute"><parent link="{_x(parent)}"/>'
                    f'<child link="{_x(child)}"/>{_origin(row_origin(row))}<axis xyz="0 0 1"/>'
                    f'<limit lower="{_f(lim.lower)}" upper="{_f(lim.upper)}" '
                    f'velocity="{_f(lim.velocity)}" effort="{_f(lim.effort)}"/>'
                    f'<dynamics damping="{_f(row.friction.viscous)}" '
                    f'friction="{_f(row.friction.coulomb)}"/></joint>')
            else:
                out.append(f'  <joint name="{_x(row.name)}" type="fixed">'
                           f'<parent link="{_x(parent)}"/><child link="{_x(child)}"/>{_origin(row_origin(row))}</joint>')
            parent = child
        if seg.tool is not None:
            tl = scaled(seg.tool_link, mass_scale.get(seg.tool_name, 1.0),
                        payload.get(seg.tool_name, 0.0))
            out.append(f'  <link name="{_x(seg.tool_name)}">{_inertial(tl)}'
                       f'{geo(seg.tool_name)}</link>')
            out.append(f'  <joint name="{_x(seg.tool_name)}_joint" type="fixed">'
                       f'<parent link="{_x(parent)}"/><child link="{_x(seg.tool_name)}"/>'
                       f'{_origin(seg.tool)}</joint>')
            if seg.tool_name in payload_links:
                out.append(payload_link(seg.tool_name, payload_links[seg.tool_name],
                                        [h for h in held if h.link == seg.tool_name]))
        last_link[seg.name] = parent
    out.append("</robot>\n")
    return "\n".join(out)
