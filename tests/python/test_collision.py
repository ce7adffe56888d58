# SPDX-License-Identifier: Apache-2.0
"""mofeas collision verdicts against an independent mesh checker, and bad-input handling.

The reference shares nothing with mofeas' C++ core: the URDF and SRDF are parsed here with
ElementTree, link poses come from pinocchio, meshes are read by trimesh and made solid by trimesh's
convex hull (qhull), the cloud is voxelised with numpy, and collisions are decided by python-fcl (its own
FCL build) between the solid convex link hulls (``fcl.Convex``), the finger boxes, one box per occupied
voxel, and the table half-space.
"""

from __future__ import annotations

import math
import pathlib
import xml.etree.ElementTree as ET

import fcl
import mofeas
import numpy as np
import pinocchio as pin
import pytest
import trimesh
from mofeas.collision import tabletop_cloud

RESOLUTION = 0.01


def _origin(element) -> np.ndarray:
    pose = np.eye(4)
    if element is None:
        return pose
    xyz = [float(v) for v in element.get("xyz", "0 0 0").split()]
    roll, pitch, yaw = (float(v) for v in element.get("rpy", "0 0 0").split())
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    pose[:3, :3] = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    pose[:3, 3] = xyz
    return pose


def _plane_distance(mesh, points: np.ndarray) -> np.ndarray:
    """max over a convex mesh's face planes of n.x - d: < 0 inside, where it is minus the distance to the surface."""
    normals = mesh.face_normals
    offsets = np.einsum("ij,ij->i", normals, mesh.vertices[mesh.faces[:, 0]])
    return (points @ normals.T - offsets).max(axis=1)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.einsum("ptk,tk->pt", p[:, None] - a, ab) / np.einsum("tk,tk->t", ab, ab), 0.0, 1.0)
    return np.linalg.norm(p[:, None] - (a + t[..., None] * ab), axis=-1)


def _distance_to_convex(mesh, points: np.ndarray) -> np.ndarray:
    """Exact distance from points to a closed convex triangle mesh's solid (0 inside), in numpy."""
    a, b, c = (mesh.vertices[mesh.faces[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    height = np.einsum("ptk,tk->pt", points[:, None] - a, n)
    foot = points[:, None] - height[..., None] * n
    inside = np.ones(height.shape, bool)
    for u, v in ((a, b), (b, c), (c, a)):  # the foot is on the inner side of every edge
        inside &= np.einsum("ptk,tk->pt", np.cross(v - u, foot - u), n) >= 0
    to_face = np.where(inside, np.abs(height), np.inf)
    edges = np.minimum.reduce([_segment_distance(points, u, v) for u, v in ((a, b), (b, c), (c, a))])
    surface = np.minimum(to_face, edges).min(axis=1)
    return np.where(_plane_distance(mesh, points) <= 0, 0.0, surface)


def _fcl_transform(pose: np.ndarray):
    return fcl.Transform(pose[:3, :3], pose[:3, 3])


class ReferenceChecker:
    """python-fcl + pinocchio + trimesh checker for the shipped Panda, built from the files alone."""

    def __init__(self, description: pathlib.Path):
        urdf_path = description / "urdf" / "panda.urdf"
        root = ET.parse(urdf_path).getroot()
        self.shapes = {}  # link -> list of (fcl geometry, origin 4x4, trimesh in link frame)
        for link in root.findall("link"):
            items = []
            for collision in link.findall("collision"):
                origin = _origin(collision.find("origin"))
                geometry = collision.find("geometry")
                mesh, box = geometry.find("mesh"), geometry.find("box")
                if mesh is not None:
                    relative = mesh.get("filename").split("package://panda_description/")[-1]
                    # Solid links: the convex hull of the STL's vertices (the meshes are convex to 1 mm);
                    # the fingers' boxes are convex too, so every reference shape is a convex solid.
                    tm = trimesh.load(description / relative, force="mesh").convex_hull
                    faces = np.hstack([np.full((len(tm.faces), 1), 3), tm.faces]).ravel().astype(np.int32)
                    items.append(
                        (fcl.Convex(np.asarray(tm.vertices, float), len(tm.faces), faces), origin, tm)
                    )
                elif box is not None:
                    size = [float(v) for v in box.get("size").split()]
                    items.append((fcl.Box(*size), origin, trimesh.creation.box(extents=size)))
            if items:
                self.shapes[link.get("name")] = items
        srdf = ET.parse(description / "srdf" / "panda.srdf").getroot()
        allowed = {frozenset((d.get("link1"), d.get("link2"))) for d in srdf.findall("disable_collisions")}
        names = sorted(self.shapes)
        self.pairs = [
            (a, b) for i, a in enumerate(names) for b in names[i + 1 :] if frozenset((a, b)) not in allowed
        ]
        self.model = pin.buildModelFromUrdf(str(urdf_path))
        self.data = self.model.createData()
        self.frames = {name: self.model.getFrameId(name) for name in self.shapes}
        self.objects = {
            name: [fcl.CollisionObject(g, fcl.Transform()) for g, _, _ in items]
            for name, items in self.shapes.items()
        }
        self.robot_manager = fcl.DynamicAABBTreeCollisionManager()
        self.robot_manager.registerObjects([o for objs in self.objects.values() for o in objs])
        self.robot_manager.setup()

    def set_scene(self, points: np.ndarray, table_plane):
        voxels = np.unique(np.floor(points * (1.0 / RESOLUTION)).astype(np.int64), axis=0)
        self.voxel_centres = (voxels + 0.5) * RESOLUTION
        self.points = points
        box = fcl.Box(RESOLUTION, RESOLUTION, RESOLUTION)
        self.scene_objects = [fcl.CollisionObject(box, fcl.Transform(c)) for c in self.voxel_centres]
        self.scene_manager = fcl.DynamicAABBTreeCollisionManager()
        self.scene_manager.registerObjects(self.scene_objects)
        self.scene_manager.setup()
        self.table = None
        if table_plane is not None:
            n, d = np.asarray(table_plane[:3], float), float(table_plane[3])
            self.table = fcl.CollisionObject(fcl.Halfspace(n, -d), fcl.Transform())  # n.x + d <= 0 solid

    def place(self, q: np.ndarray, opening: float):
        config = np.concatenate([q, [opening / 2, opening / 2]])
        pin.forwardKinematics(self.model, self.data, config)
        pin.updateFramePlacements(self.model, self.data)
        self.poses = {}
        for name, items in self.shapes.items():
            link_pose = self.data.oMf[self.frames[name]].homogeneous
            self.poses[name] = link_pose
            for obj, (_, origin, _) in zip(self.objects[name], items):
                obj.setTransform(_fcl_transform(link_pose @ origin))
        self.robot_manager.update()

    def is_valid(self, q: np.ndarray, opening: float) -> bool:
        self.place(q, opening)
        request = fcl.CollisionRequest(num_max_contacts=1)
        data = fcl.CollisionData(request, fcl.CollisionResult())
        self.scene_manager.collide(self.robot_manager, data, fcl.defaultCollisionCallback)
        if data.result.is_collision:
            return False
        if self.table is not None:
            for objs in self.objects.values():
                for obj in objs:
                    if fcl.collide(obj, self.table, request, fcl.CollisionResult()):
                        return False
        for a, b in self.pairs:
            for oa in self.objects[a]:
                for ob in self.objects[b]:
                    if fcl.collide(oa, ob, request, fcl.CollisionResult()):
                        return False
        return True

    def distance_to_points(self, q: np.ndarray, opening: float) -> float:
        """Smallest distance from the robot's solids to a cloud point (0 inside; trimesh, exact)."""
        self.place(q, opening)
        best = np.inf
        for name, items in self.shapes.items():
            for _, origin, tm in items:
                mesh = tm.copy()
                mesh.apply_transform(self.poses[name] @ origin)
                lo, hi = mesh.bounds[0] - 0.03, mesh.bounds[1] + 0.03
                near = self.points[np.all((self.points >= lo) & (self.points <= hi), axis=1)]
                if len(near):
                    best = min(best, float(_distance_to_convex(mesh, near).min()))
        return best


@pytest.fixture(scope="module")
def reference():
    return ReferenceChecker(mofeas.asset_dir())


def test_verdicts_agree_with_independent_python_fcl(panda, reference):
    points, table_plane = tabletop_cloud(10000, seed=7)
    scene = mofeas.Scene.from_points(points, resolution_m=RESOLUTION, table_plane=table_plane)
    reference.set_scene(points, table_plane)
    assert scene.occupied_leaf_count == len(reference.voxel_centres)
    checker = mofeas.CollisionChecker(panda, scene)
    rng = np.random.default_rng(2026)
    n = 2000
    lower, upper = np.asarray(panda.lower_limits), np.asarray(panda.upper_limits)
    configs = rng.uniform(lower, upper, (n, 7))
    openings = rng.uniform(0.0, panda.max_opening, n)
    ours = np.array([checker.is_valid(q, o) for q, o in zip(configs, openings)])
    theirs = np.array([reference.is_valid(q, o) for q, o in zip(configs, openings)])
    disagree = np.flatnonzero(ours != theirs)
    unexplained = []
    for i in disagree:
        distance = reference.distance_to_points(configs[i], openings[i])
        # Octree quantisation: a voxel box reaches at most one voxel diagonal from its point.
        if distance > math.sqrt(3) * RESOLUTION:
            unexplained.append((int(i), distance))
    agreement = 1.0 - len(disagree) / n
    print(
        f"\ncollision agreement with python-fcl: {n - len(disagree)}/{n} = {100 * agreement:.2f}% "
        f"({int((~theirs).sum())} colliding in the reference, {int((~ours).sum())} in mofeas); "
        f"{len(disagree)} disagreements, {len(unexplained)} not explained by quantisation"
    )
    assert 0.1 * n < (~theirs).sum() < 0.9 * n, "the mix must contain both verdicts"
    assert agreement >= 0.995
    assert not unexplained, unexplained


def test_contacts_name_the_same_links_as_the_reference(panda, reference):
    points, table_plane = tabletop_cloud(6000, seed=3)
    scene = mofeas.Scene.from_points(points, resolution_m=RESOLUTION, table_plane=table_plane)
    reference.set_scene(points, table_plane)
    checker = mofeas.CollisionChecker(panda, scene)
    rng = np.random.default_rng(5)
    request = fcl.CollisionRequest(num_max_contacts=1)
    compared = with_contacts = 0
    for q in rng.uniform(panda.lower_limits, panda.upper_limits, (200, 7)):
        ours = {(link, other) for link, other in checker.contacts(q, 0.04)}
        reference.place(q, 0.04)
        theirs = set()
        for name, objs in reference.objects.items():
            for obj in objs:
                manager_data = fcl.CollisionData(request, fcl.CollisionResult())
                reference.scene_manager.collide(obj, manager_data, fcl.defaultCollisionCallback)
                if manager_data.result.is_collision:
                    theirs.add((name, "scene"))
                if fcl.collide(obj, reference.table, request, fcl.CollisionResult()):
                    theirs.add((name, "table"))
        for a, b in reference.pairs:
            if any(
                fcl.collide(oa, ob, request, fcl.CollisionResult())
                for oa in reference.objects[a]
                for ob in reference.objects[b]
            ):
                theirs.add((a, b))
        ours = {tuple(sorted(c)) if c[1] not in ("scene", "table") else c for c in ours}
        theirs = {tuple(sorted(c)) if c[1] not in ("scene", "table") else c for c in theirs}
        if ours == theirs:
            compared += 1
        with_contacts += bool(theirs)
    assert compared >= 198, compared
    assert with_contacts > 20


def _inside_voxels(
    reference, link: str, q: np.ndarray, opening: float, clearance: float = 0.002
) -> np.ndarray:
    """Centres of the voxels around ``link``'s hull centre whose boxes lie inside it, > clearance from its surface."""
    reference.place(q, opening)
    ((_, origin, tm),) = reference.shapes[link]
    mesh = tm.copy()
    mesh.apply_transform(reference.poses[link] @ origin)
    base = np.floor(mesh.vertices.mean(axis=0) / RESOLUTION)
    offsets = np.array([[x, y, z] for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)], float)
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    keep = []
    for offset in offsets:
        lo = (base + offset) * RESOLUTION
        if _plane_distance(mesh, lo + RESOLUTION * corners).max() < -clearance:
            keep.append(lo + 0.5 * RESOLUTION)
    return np.array(keep)


def test_a_cluster_engulfed_by_the_hand_collides(panda, reference):
    """Voxels wholly inside the hand (touching no triangle): a contact for the arm and the gripper query."""
    q, opening = np.asarray(mofeas.HOME), 0.04
    points = _inside_voxels(reference, "panda_hand", q, opening)
    assert len(points) >= 4
    scene = mofeas.Scene.from_points(points, resolution_m=RESOLUTION)
    assert scene.occupied_leaf_count == len(points)
    reference.set_scene(points, None)
    assert not reference.is_valid(q, opening)  # python-fcl's solid hull agrees
    tcp = panda.tcp_pose(q)
    for early_out in (True, False):
        checker = mofeas.CollisionChecker(panda, scene, early_out=early_out)
        assert not checker.is_valid(q, opening)
        assert checker.contacts(q, opening) == [("panda_hand", "scene")]
        assert not checker.is_valid_batch(q[None], opening)[0]
        assert checker.gripper_in_collision(tcp, opening)
        assert checker.gripper_in_collision_batch(tcp[None], opening)[0]
        assert checker.gripper_contacts(tcp, opening) == [("panda_hand", "scene")]
        # The triangle-surface representation misses it: the cluster touches no triangle.
        surface = mofeas.CollisionChecker(
            mofeas.RobotGeometry(panda, solid_links=False), scene, early_out=early_out
        )
        assert surface.is_valid(q, opening)
        assert not surface.gripper_in_collision(tcp, opening)
    assert (
        mofeas.RobotGeometry(panda).settings.solid_links
        and not mofeas.RobotGeometry(panda, solid_links=False).settings.solid_links
        and not mofeas.RobotGeometry(panda, mofeas.GeometrySettings(solid_links=False)).settings.solid_links
    )


def test_settings_structs_reach_every_knob(panda):
    """The collision settings are plain read-write structs; the keywords replace single fields."""
    points, table_plane = tabletop_cloud(2000, seed=4)
    scene_settings = mofeas.SceneSettings(resolution_m=0.02, table_plane=table_plane)
    scene_settings.distance_field_margin_m = 0.1
    scene_settings.distance_field_max_cells = 1 << 16
    scene = mofeas.Scene.from_points(points, scene_settings)
    got = scene.settings
    assert (got.resolution_m, got.distance_field_margin_m, got.distance_field_max_cells) == (
        0.02,
        0.1,
        1 << 16,
    )
    np.testing.assert_array_equal(got.table_plane, table_plane)
    coarse = mofeas.Scene.from_points(points, resolution_m=0.02)
    fine = mofeas.Scene.from_points(points)
    assert coarse.occupied_leaf_count == scene.occupied_leaf_count < fine.occupied_leaf_count
    assert coarse.settings.table_plane is None
    assert mofeas.Scene.from_points(points, scene_settings, resolution_m=0.01).settings.resolution_m == 0.01

    checker_settings = mofeas.CheckerSettings(early_out=False, self_collision=False)
    checker_settings.early_out_margin_m = 0.002
    checker = mofeas.CollisionChecker(panda, scene, checker_settings)
    got = checker.settings
    assert (got.early_out, got.self_collision, got.early_out_margin_m, got.leaf_test) == (
        False,
        False,
        0.002,
        True,
    )
    assert mofeas.CollisionChecker(panda, scene, checker_settings, early_out=True).settings.early_out
    q = np.asarray(mofeas.HOME)
    assert checker.is_valid(q) == mofeas.CollisionChecker(panda, scene).is_valid(q)

    geometry = mofeas.RobotGeometry(panda, mofeas.GeometrySettings(max_spheres_per_link=4))
    assert geometry.settings == mofeas.GeometrySettings(max_spheres_per_link=4)
    assert mofeas.CollisionChecker(geometry, scene).is_valid(q) == checker.is_valid(q)

    with pytest.raises(mofeas.InvalidInputError, match=r"SceneSettings\.resolution_m = 0\.5"):
        mofeas.SceneSettings(resolution_m=0.5).validate()
    with pytest.raises(mofeas.InvalidInputError, match=r"SceneSettings\.distance_field_margin_m = -1"):
        mofeas.Scene.from_points(points, mofeas.SceneSettings(distance_field_margin_m=-1.0))
    with pytest.raises(ValueError, match=r"SceneSettings\.table_plane: expected shape \(4,\)"):
        scene_settings.table_plane = [0.0, 0.0, 1.0]
    with pytest.raises(mofeas.InvalidInputError, match=r"CheckerSettings\.early_out_margin_m = 0\.5"):
        mofeas.CollisionChecker(panda, scene, mofeas.CheckerSettings(early_out_margin_m=0.5))
    with pytest.raises(mofeas.InvalidInputError, match=r"GeometrySettings\.max_spheres_per_link = 0"):
        mofeas.RobotGeometry(panda, mofeas.GeometrySettings(max_spheres_per_link=0))
    with pytest.raises(
        mofeas.InvalidInputError, match="robot_model: expected a RobotModel or a RobotGeometry"
    ):
        mofeas.CollisionChecker("panda", scene)


def test_a_cluster_engulfed_by_an_arm_link_collides(panda, reference):
    q = np.asarray(mofeas.HOME)
    for link in ("panda_link4", "panda_link6"):
        points = _inside_voxels(reference, link, q, 0.0)
        assert len(points) >= 1, link
        scene = mofeas.Scene.from_points(points, resolution_m=RESOLUTION)
        checker = mofeas.CollisionChecker(panda, scene)
        assert (link, "scene") in checker.contacts(q), link
        assert not checker.gripper_in_collision(panda.tcp_pose(q), 0.0)
        assert mofeas.CollisionChecker(mofeas.RobotGeometry(panda, solid_links=False), scene).is_valid(q)


def test_early_out_and_batch_match_the_exact_path(panda):
    points, table_plane = tabletop_cloud(20000, seed=11)
    scene = mofeas.Scene.from_points(points, table_plane=table_plane)
    fast = mofeas.CollisionChecker(panda, scene)
    exact = mofeas.CollisionChecker(panda, scene, early_out=False)
    configs = np.random.default_rng(1).uniform(panda.lower_limits, panda.upper_limits, (3000, 7))
    batch = fast.is_valid_batch(configs, 0.02)
    assert batch.dtype == np.bool_ and batch.shape == (3000,)
    np.testing.assert_array_equal(batch, exact.is_valid_batch(configs, 0.02))
    np.testing.assert_array_equal(batch[:50], [fast.is_valid(q, 0.02) for q in configs[:50]])
    assert fast.exact_tests < exact.exact_tests / 4
    assert fast.is_valid_batch(np.zeros((0, 7))).shape == (0,)


def test_gripper_query_and_ball_removal(panda):
    grid = np.stack(np.meshgrid(np.arange(0.3, 0.9, 0.01), np.arange(-0.3, 0.3, 0.01), [0.0]), -1).reshape(
        -1, 3
    )
    scene = mofeas.Scene.from_points(grid)
    checker = mofeas.CollisionChecker(panda, scene)
    tcp = np.diag([1.0, -1.0, -1.0, 1.0])  # pointing down
    tcp[:3, 3] = [0.6, 0.0, 0.005]
    assert checker.gripper_in_collision(tcp, 0.08)
    names = {link for link, _ in checker.gripper_contacts(tcp, 0.08)}
    assert names <= {"panda_hand", "panda_leftfinger", "panda_rightfinger"} and names
    carved = scene.without_ball([0.6, 0.0, 0.0], 0.1)
    assert len(carved.points) == int((np.linalg.norm(grid - [0.6, 0.0, 0.0], axis=1) > 0.1).sum())
    assert len(scene.points) == len(grid)
    checker.set_scene(carved)
    assert not checker.gripper_in_collision(tcp, 0.08)
    tcp[:3, 3] = [0.6, 0.0, 0.3]
    assert not mofeas.CollisionChecker(panda, scene).gripper_in_collision(tcp, 0.0)


def test_gripper_batch_matches_single_queries_and_the_arm(panda):
    points, table_plane = tabletop_cloud(20000, seed=13)
    scene = mofeas.Scene.from_points(points, table_plane=table_plane)
    checker = mofeas.CollisionChecker(panda, scene)
    exact = mofeas.CollisionChecker(panda, scene, early_out=False)
    configs = np.random.default_rng(9).uniform(panda.lower_limits, panda.upper_limits, (1500, 7))
    poses = panda.fk(configs)
    batch = checker.gripper_in_collision_batch(poses, 0.05)
    assert batch.shape == (1500,) and 20 < batch.sum() < 1480
    np.testing.assert_array_equal(batch, exact.gripper_in_collision_batch(poses, 0.05))
    np.testing.assert_array_equal(batch[:100], [checker.gripper_in_collision(p, 0.05) for p in poses[:100]])
    gripper = {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    for q, hit in zip(configs[:300], batch[:300]):
        arm = any(
            link in gripper and other in ("scene", "table") for link, other in checker.contacts(q, 0.05)
        )
        assert arm == hit
    bad = poses[:3].copy()
    bad[1, 3, 3] = 2.0
    with pytest.raises(mofeas.InvalidInputError, match=r"tcp_poses\[1\]"):
        checker.gripper_in_collision_batch(bad, 0.05)
    bad = poses[:3].copy()
    bad[2, 0, 0] = 3.0
    with pytest.raises(mofeas.InvalidInputError, match=r"tcp_poses\[2\].*rotation"):
        checker.gripper_in_collision_batch(bad, 0.05)


def test_bad_input_is_rejected(panda):
    points, _ = tabletop_cloud(500, seed=1)
    bad = points.copy()
    bad[7, 2] = np.nan
    with pytest.raises(ValueError, match="points"):
        mofeas.Scene.from_points(bad)
    bad[7, 2] = np.inf
    with pytest.raises(ValueError, match="points"):
        mofeas.Scene.from_points(bad)
    with pytest.raises(ValueError, match="shape"):
        mofeas.Scene.from_points(points[:, :2])
    with pytest.raises(ValueError, match="shape"):
        mofeas.Scene.from_points(points.ravel())
    with pytest.raises(ValueError, match="dtype"):
        mofeas.Scene.from_points(points.astype(np.complex128))
    with pytest.raises(ValueError):
        mofeas.Scene.from_points(points.astype(str))
    with pytest.raises(mofeas.InvalidInputError, match="empty"):
        mofeas.Scene.from_points(np.zeros((0, 3)))
    assert mofeas.Scene.from_points(np.zeros((0, 3)), table_plane=[0, 0, 1, 0.01]).occupied_leaf_count == 0
    with pytest.raises(mofeas.InvalidInputError, match="resolution"):
        mofeas.Scene.from_points(points, resolution_m=-0.01)
    with pytest.raises(ValueError, match="table_plane"):
        mofeas.Scene.from_points(points, table_plane=[0, 0, 0, 1])
    with pytest.raises(ValueError, match="table_plane"):
        mofeas.Scene.from_points(points, table_plane=[0, 0, 1])

    scene = mofeas.Scene.from_points(points)
    with pytest.raises(ValueError, match="center"):
        scene.without_ball([np.nan, 0, 0], 0.1)
    with pytest.raises(mofeas.InvalidInputError, match="radius"):
        scene.without_ball([0, 0, 0], -0.1)

    checker = mofeas.CollisionChecker(panda, scene)
    q = np.array(mofeas.HOME)
    for broken in (np.r_[q[:3], np.nan, q[4:]], np.r_[np.inf, q[1:]]):
        with pytest.raises(ValueError):
            checker.is_valid(broken)
        with pytest.raises(ValueError):
            checker.contacts(broken)
    with pytest.raises(ValueError, match="shape"):
        checker.is_valid(q[:6])
    out_of_limits = q.copy()
    out_of_limits[3] = 0.3
    with pytest.raises(mofeas.InvalidInputError, match="panda_joint4"):
        checker.is_valid(out_of_limits)
    batch = np.tile(q, (5, 1))
    batch[3] = out_of_limits
    with pytest.raises(mofeas.InvalidInputError, match=r"q\[3\]"):
        checker.is_valid_batch(batch)
    batch[3, 0] = np.nan
    with pytest.raises(ValueError):
        checker.is_valid_batch(batch)
    with pytest.raises(ValueError, match="shape"):
        checker.is_valid_batch(batch[:, :6])
    with pytest.raises(ValueError, match="dtype"):
        checker.is_valid_batch(batch.astype(object))
    for opening in (-0.01, 0.2, np.nan):
        with pytest.raises(mofeas.InvalidInputError, match="opening"):
            checker.is_valid(q, opening)
    pose = np.eye(4)
    pose[0, 3] = np.nan
    with pytest.raises(ValueError, match="tcp_pose"):
        checker.gripper_in_collision(pose, 0.0)
    with pytest.raises(ValueError, match="tcp_pose"):
        checker.gripper_in_collision(np.eye(3), 0.0)
    skewed = np.eye(4)
    skewed[0, 0] = 2.0
    with pytest.raises(mofeas.InvalidInputError, match="rotation"):
        checker.gripper_in_collision(skewed, 0.0)
    assert checker.is_valid(q)  # the checker still works after all of that


def test_reference_distance_helper_is_exact_on_a_box():
    """The reference's point-to-solid distance (used to explain disagreements) on a case known by hand."""
    box = trimesh.creation.box(extents=[1.0, 2.0, 3.0])
    points = np.array([[2.0, 0, 0], [1.5, 2.0, 0], [1.0, 1.5, 2.0], [0.1, 0.2, 0.3], [0.5, 0, 0]])
    expected = [1.5, math.hypot(1.0, 1.0), math.sqrt(0.25 + 0.25 + 0.25), 0.0, 0.0]
    np.testing.assert_allclose(_distance_to_convex(box, points), expected, atol=1e-12)
    np.testing.assert_allclose(_plane_distance(box, points[3:4]), [max(0.1 - 0.5, 0.2 - 1.0, 0.3 - 1.5)])
