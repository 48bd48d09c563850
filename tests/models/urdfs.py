"""Small URDFs written for the tests: one-joint arms and a planar two-link arm."""

from __future__ import annotations

from pathlib import Path


def _inertial(m: float, xyz: str, ixx: float, iyy: float, izz: float) -> str:
    return (
        f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{m}"/>'
        f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>'
    )


def one_joint(
    kind: str,
    *,
    mass: float = 2.5,
    izz: float = 0.04,
    com: float = 0.1,
    tool: float = 0.3,
    damping: float = 1.5,
    friction: float = 0.0,
    effort: float = 40.0,
    velocity: float = 1.2,
) -> str:
    """A horizontal slider along x (``prismatic``) or a link turning about the vertical z.

    The revolute link's centre of mass sits ``com`` m from the axis along x, the
    tool frame ``tool`` m along x; gravity acts along -z so it never loads the joint.
    """
    axis = "1 0 0" if kind == "prismatic" else "0 0 1"
    return f"""<?xml version="1.0"?>
<robot name="one_{kind}">
  <link name="base">{_inertial(1.0, "0 0 0", 0.01, 0.01, 0.01)}</link>
  <link name="link">{_inertial(mass, f"{com} 0 0", 0.01, 0.01, izz)}</link>
  <link name="tool_link"/>
  <joint name="j1" type="{kind}">
    <parent link="base"/><child link="link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="{axis}"/>
    <limit lower="-1.0" upper="1.0" effort="{effort}" velocity="{velocity}"/>
    <dynamics damping="{damping}" friction="{friction}"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link"/><child link="tool_link"/><origin xyz="{tool} 0 0" rpy="0 0 0"/>
  </joint>
</robot>
"""


def two_link(
    m1: float = 3.0,
    m2: float = 2.0,
    l1: float = 0.5,
    l2: float = 0.4,
    lc1: float = 0.25,
    lc2: float = 0.2,
    i1: float = 0.06,
    i2: float = 0.03,
) -> str:
    """A planar two-link arm in the x-y plane (joints about z), tool at the second link's end."""
    return f"""<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="link1">{_inertial(m1, f"{lc1} 0 0", 0.01, 0.01, i1)}</link>
  <link name="link2">{_inertial(m2, f"{lc2} 0 0", 0.01, 0.01, i2)}</link>
  <link name="tip"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="link1"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="50" velocity="2"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/><origin xyz="{l1} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="30" velocity="3"/>
  </joint>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/><child link="tip"/><origin xyz="{l2} 0 0"/>
  </joint>
</robot>
"""


def write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text)
    return p
