"""Robot descriptions the tests share: URDF texts and a DH table."""

import numpy as np

#: (a, alpha, d, theta, kind) rows: a 6-joint arm with revolute and prismatic joints, offsets
#: and twists.
DH_TABLE = [
    (0.0, np.pi / 2, 0.33, 0.0, "revolute"),
    (0.42, 0.0, 0.0, -np.pi / 2, "revolute"),
    (0.05, np.pi / 2, 0.1, 0.3, "prismatic"),
    (0.0, -np.pi / 2, 0.4, 0.0, "revolute"),
    (0.0, np.pi / 2, 0.0, 0.2, "revolute"),
    (0.0, 0.0, 0.08, 0.0, "revolute"),
]

#: A lift and a swing joint, with position and velocity limits, and a fixed tool frame.
TWO_LINKS = """<robot name="two">
  <link name="base"/><link name="a"/><link name="b"/><link name="tool"/>
  <joint name="lift" type="prismatic"><parent link="base"/><child link="a"/>
    <origin xyz="0.1 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="0.05" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="swing" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.1" rpy="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="b"/><child link="tool"/>
    <origin xyz="0.4 0 0"/></joint>
</robot>"""
