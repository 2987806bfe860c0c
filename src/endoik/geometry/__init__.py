"""Geometry for collision avoidance: the world (:class:`Scene`), the robot's collision bodies
(:class:`RobotGeometry`) and the constraint that keeps them apart along the motion
(:class:`Collision`). Distances come from coal, imported only when a shape is queried."""

from endoik.geometry import collision_kind as _collision_kind  # noqa: F401  (registers it)
from endoik.geometry.capsules import CapsuleGeometry, robot_geometry
from endoik.geometry.collision import Collision
from endoik.geometry.robot import RobotBody, RobotGeometry
from endoik.geometry.scene import Scene
from endoik.geometry.shapes import Box, Capsule, Cylinder, Mesh, Shape, Sphere, pose_matrix

__all__ = ["Box", "Capsule", "CapsuleGeometry", "Collision", "Cylinder", "Mesh", "RobotBody",
           "RobotGeometry", "Scene", "Shape", "Sphere", "pose_matrix", "robot_geometry"]
