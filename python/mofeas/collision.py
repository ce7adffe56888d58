# SPDX-License-Identifier: Apache-2.0
"""Collision checking of the robot against a point-cloud scene (FCL + OctoMap, in the C++ core).

``Scene.from_points(points, resolution_m=0.01, table_plane=None)`` builds an OctoMap octree with one
occupied voxel per point (no ray casting) and an optional table half-space ``(nx, ny, nz, d)``, solid where
``n.x + d <= 0``. ``CollisionChecker(robot_model, scene, self_collision=True, early_out=True)`` answers
``is_valid``, ``is_valid_batch`` (GIL released), ``contacts``, ``gripper_in_collision`` and
``gripper_contacts``. Every verdict comes from FCL; the early-out only skips FCL tests that conservative
sphere covers prove cannot touch, so it changes speed, never answers.

Collision meshes are FCL triangle surfaces: an obstacle voxel lying wholly inside a link's hull, touching
none of its triangles, is not a contact. Boxes (the fingers) are solid.
"""

from __future__ import annotations

from mofeas._core import CollisionChecker, RobotGeometry, Scene

__all__ = ["CollisionChecker", "RobotGeometry", "Scene"]
