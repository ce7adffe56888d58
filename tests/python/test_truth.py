# SPDX-License-Identifier: Apache-2.0
"""Ground truth of synthetic scenes (``mofeas.data.truth``, the shard's ``truth`` group): derived from the
layout and checked against its meshes, round-tripped through a shard, meshes rebuilt (tiled copies merged,
scale before pose), and a clear error for scenes without truth."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
import trimesh
from mofeas.data import objects, scenes, truth
from mofeas.io import shards
from scipy.spatial import cKDTree

SETTINGS = scenes.SceneSettings(objects_per_scene=3)


@pytest.fixture(scope="module")
def layouts():
    # layouts only (no sensing or grasps): a plain scene and a tiled one (3 copies of each object)
    return {
        "train": scenes.build_scene("train", 2, 0, SETTINGS),
        "cluttered": scenes.build_scene("cluttered", 1000, 0, scenes.SceneSettings(objects_per_scene=2)),
    }


def _library_posed(mesh_id, scale, pose) -> np.ndarray:
    """Independent of truth.py: per-axis scale in the library frame, then the rigid pose."""
    v = objects.object_mesh(int(mesh_id)).vertices * scale
    return trimesh.transform_points(v, pose)


def _cloud(scene: scenes.SynthScene, t: shards.SceneTruth) -> shards.ShardScene:
    """A small cloud of the layout: a few vertices of every object plus table points, no grasps."""
    pts = [np.array([[0.1, 0.1, 0.0], [-0.1, 0.2, 0.0]])]
    ids = [np.array([-1, -1])]
    for o in scene.objects:
        pts.append(o.mesh.vertices[:5])
        ids.append(np.full(5, o.object_id))
    ids = np.concatenate(ids)
    base = scene.robot_base_pose
    return shards.ShardScene(
        scene.scene_id,
        "realsense",
        0,
        np.concatenate(pts),
        ids,
        ids >= 0,
        base,
        [0, 0, 1, 0],
        np.zeros((0, 17)),
        truth=t,
    )


@pytest.mark.parametrize("split", ["train", "cluttered"])
def test_posed_library_meshes_are_the_layout_meshes(layouts, split):
    scene = layouts[split]
    t = truth.scene_truth(scene)
    assert t.object_ids.tolist() == scene.object_ids and len(t) == len(scene.objects)
    np.testing.assert_array_equal(t.mesh_ids, t.object_ids)  # today: one library mesh per object id
    np.testing.assert_array_equal(t.scales, np.ones((len(t), 3)))
    for k, o in enumerate(scene.objects):
        np.testing.assert_array_equal(t.poses[k], o.pose)
        v = _library_posed(t.mesh_ids[k], t.scales[k], t.poses[k])
        assert np.abs(v - o.mesh.vertices).max() <= 1e-9
        np.testing.assert_array_equal(objects.object_mesh(int(t.mesh_ids[k])).faces, o.mesh.faces)
    # the table fixture is the layout's table box, its top face on z = 0
    assert t.fixture_kinds == ["table"]
    kind, box = truth.fixture_meshes(_cloud(scene, t))[0]
    np.testing.assert_allclose(box.bounds, scene.table_mesh().bounds, atol=1e-12)
    assert box.bounds[1, 2] == pytest.approx(0.0, abs=1e-12) and box.volume == pytest.approx(
        scene.table_mesh().volume
    )
    if split == "cluttered":  # tiled: every id three times, poses differ by the tile spacing
        ids = t.object_ids.tolist()
        assert len(ids) == 3 * len(set(ids)) and all(ids.count(i) == 3 for i in ids)


def test_scene_truth_refuses_a_layout_it_does_not_reproduce(layouts):
    scene = layouts["train"]
    moved = dataclasses.replace(scene, objects=list(scene.objects))
    mesh = moved.objects[1].mesh.copy()
    mesh.apply_translation((0.0, 0.0, 1e-6))  # the mesh moved, its recorded pose did not
    moved.objects[1] = dataclasses.replace(moved.objects[1], mesh=mesh)
    with pytest.raises(ValueError, match=r"object 1 \(id \d+\): the posed library mesh is 1e-06 m off"):
        truth.scene_truth(moved)
    assert truth.scene_truth(moved, tolerance_m=1e-5).object_ids.tolist() == scene.object_ids
    other_id = (moved.objects[1].object_id + 1) % 88
    moved.objects[1] = dataclasses.replace(moved.objects[1], mesh=objects.object_mesh(other_id))
    with pytest.raises(ValueError, match="object 1"):
        truth.scene_truth(moved)


@pytest.mark.parametrize("split", ["train", "cluttered"])
def test_truth_round_trips_and_rebuilds_the_meshes(layouts, split, tmp_path):
    scene = layouts[split]
    cloud = _cloud(scene, truth.scene_truth(scene))
    path = shards.write_shard(tmp_path / "s.h5", [cloud], split, "synthetic", "test")
    read = shards.read_shard(path).scenes["000000"]
    assert read.truth is not None
    np.testing.assert_array_equal(read.truth.poses, cloud.truth.poses)
    np.testing.assert_array_equal(read.truth.object_ids, cloud.truth.object_ids)
    assert read.truth.fixture_kinds == ["table"]
    meshes = truth.object_meshes(read)
    assert list(meshes) == list(dict.fromkeys(scene.object_ids))  # keyed by id, scene order, copies merged
    for oid, mesh in meshes.items():
        copies = [o.mesh for o in scene.objects if o.object_id == oid]
        assert len(mesh.vertices) == sum(len(c.vertices) for c in copies)
        assert len(mesh.faces) == sum(len(c.faces) for c in copies)
        np.testing.assert_allclose(mesh.vertices, np.concatenate([c.vertices for c in copies]), atol=1e-9)
        assert mesh.volume == pytest.approx(sum(c.volume for c in copies), rel=1e-9)
        # the cloud's points of the object (layout mesh vertices) lie on the rebuilt mesh
        on = read.points[read.object_ids == oid].astype(np.float64)
        assert cKDTree(mesh.vertices).query(on)[0].max() < 1e-6


def test_scale_is_applied_before_the_pose(tmp_path):
    R = trimesh.transformations.rotation_matrix(0.7, [0.3, -0.5, 0.8])
    R[:3, 3] = [0.05, -0.1, 0.2]
    scale = np.array([2.0, 0.5, 1.25])
    t = shards.SceneTruth([64], [64], [scale], [R], ["table"], [np.eye(4)], [[1.0, 1.0, 0.03]])
    cloud = shards.ShardScene(0, "kinect", 0, np.zeros((0, 3)), [], [], np.eye(4), [0, 0, 1, 0], [], truth=t)
    read = shards.read_shard(shards.write_shard(tmp_path / "s.h5", [cloud], "novel")).scenes["000000"]
    mesh = truth.object_meshes(read)[64]
    expected = objects.object_mesh(64).copy()
    expected.apply_transform(np.diag([*scale, 1.0]))  # scale in the library frame ...
    expected.apply_transform(R)  # ... then move
    np.testing.assert_allclose(mesh.vertices, expected.vertices, atol=1e-12)
    assert mesh.volume > 0 and mesh.volume == pytest.approx(objects.object_mesh(64).volume * scale.prod())
    swapped = trimesh.transform_points(objects.object_mesh(64).vertices, R) * scale  # pose, then scale
    assert np.abs(mesh.vertices - swapped).max() > 1e-3  # the order matters for this pose and scale
    np.testing.assert_allclose(mesh.vertices, _library_posed(64, scale, R), atol=1e-12)


def test_scenes_without_truth_raise_naming_the_scene(tmp_path):
    plain = shards.ShardScene(17, "kinect", 3, np.zeros((0, 3)), [], [], np.eye(4), [0, 0, 1, 0], [])
    with pytest.raises(ValueError, match=r"scene 17 \(camera kinect, frame 3\): no ground truth"):
        truth.object_meshes(plain)
    path = shards.write_shard(tmp_path / "graspnet_like.h5", [plain], "seen", "graspnet")
    read = shards.read_shard(path)
    with pytest.raises(ValueError, match=re.escape(f"{path} scene 000000: no ground truth")):
        truth.fixture_meshes(read.scenes["000000"], where=f"{path} scene 000000")
