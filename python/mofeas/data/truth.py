# SPDX-License-Identifier: Apache-2.0
"""Ground truth of synthetic scenes: what made a scene, as stored in a shard's ``truth`` group (schema v2).

:func:`scene_truth` derives a :class:`~mofeas.io.shards.SceneTruth` from a built layout
(:class:`mofeas.data.scenes.SynthScene`) and checks that the library meshes, scaled and posed as it says,
reproduce the layout's meshes. :func:`object_meshes` and :func:`fixture_meshes` rebuild the true surfaces of
a scene read from a shard, in the table frame, for audits of the labels against the real geometry.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import trimesh

from mofeas.data import objects
from mofeas.io import shards

if TYPE_CHECKING:
    from mofeas.data.scenes import SynthScene

#: ``fixture_kinds`` entry of the table top (always fixture 0 of a synthetic scene).
TABLE = "table"
#: Largest vertex deviation (m) :func:`scene_truth` accepts between a posed library mesh and the scene's mesh.
MESH_TOLERANCE_M = 1e-9


def posed_vertices(mesh_id: int, scale, pose) -> np.ndarray:
    """Vertices ``[V, 3]`` of library mesh ``mesh_id`` scaled per axis by ``scale``, then moved by ``pose``
    (the ``truth`` group's convention: ``pose @ [scale * v, 1]``)."""
    v = np.asarray(objects.object_mesh(int(mesh_id)).vertices, dtype=np.float64)
    pose = np.asarray(pose, dtype=np.float64)
    return (v * np.asarray(scale, dtype=np.float64)) @ pose[:3, :3].T + pose[:3, 3]


def posed_mesh(mesh_id: int, scale, pose) -> trimesh.Trimesh:
    """Library mesh ``mesh_id`` scaled by ``scale`` then moved by ``pose`` (a new mesh; the library's is
    cached and left alone). Scales are positive and poses proper rotations: the faces keep their winding."""
    faces = np.asarray(objects.object_mesh(int(mesh_id)).faces).copy()
    return trimesh.Trimesh(vertices=posed_vertices(mesh_id, scale, pose), faces=faces, process=False)


def box_fixture(extents, pose) -> trimesh.Trimesh:
    """A solid box of edge lengths ``extents`` centred at ``pose`` (a fixture of the ``truth`` group)."""
    return trimesh.creation.box(
        extents=np.asarray(extents, dtype=np.float64), transform=np.asarray(pose, dtype=np.float64)
    )


def table_fixture(scene: SynthScene) -> tuple[str, np.ndarray, np.ndarray]:
    """``(kind, pose, extents)`` of the table top of a layout: the box of :meth:`SynthScene.table_mesh`, its top
    face at z = 0."""
    pose = np.eye(4)
    pose[2, 3] = -scene.table_thickness_m / 2
    extents = np.array([2 * scene.table_half_x_m, 2 * scene.table_half_y_m, scene.table_thickness_m])
    return TABLE, pose, extents


def scene_truth(scene: SynthScene, tolerance_m: float = MESH_TOLERANCE_M) -> shards.SceneTruth:
    """The ground truth of a built layout: its objects (library mesh, scale, pose) and fixtures (the table
    top, then the structured family's boxes, whose cloud points carry object id
    ``environments.FIXTURE_ID_BEGIN + j``).

    The library already bakes each object's scale into its mesh, so scales are 1 and the mesh id is the
    object id; the truth is only returned once every posed library mesh matches the layout's mesh (same
    faces, vertices within ``tolerance_m``).

    Raises:
        ValueError: a layout mesh that the truth does not reproduce, naming the scene and object.
    """
    ids = np.array([o.object_id for o in scene.objects], dtype=np.int32)
    scales = np.ones((len(ids), 3))
    poses = np.array([o.pose for o in scene.objects], dtype=np.float64).reshape(-1, 4, 4)
    for k, o in enumerate(scene.objects):
        library = objects.object_mesh(int(ids[k]))
        where = f"scene {scene.scene_id} ({scene.split}) object {k} (id {o.object_id})"
        if not np.array_equal(np.asarray(library.faces), np.asarray(o.mesh.faces)):
            raise ValueError(f"{where}: its mesh's faces are not the library mesh's")
        v = posed_vertices(ids[k], scales[k], poses[k])
        if v.shape != o.mesh.vertices.shape:
            raise ValueError(f"{where}: {len(o.mesh.vertices)} vertices, the library mesh has {len(v)}")
        err = float(np.abs(v - o.mesh.vertices).max()) if len(v) else 0.0
        if not err <= tolerance_m:
            raise ValueError(
                f"{where}: the posed library mesh is {err:.3g} m off the scene's mesh (tolerance "
                f"{tolerance_m:g} m)"
            )
    kind, pose, extents = table_fixture(scene)
    fixtures = list(getattr(scene, "fixtures", []) or [])
    return shards.SceneTruth(
        object_ids=ids,
        mesh_ids=ids.copy(),
        scales=scales,
        poses=poses,
        fixture_kinds=[kind] + [f.kind for f in fixtures],
        fixture_poses=np.array([pose] + [f.pose for f in fixtures], dtype=np.float64),
        fixture_extents=np.array([extents] + [f.extents for f in fixtures], dtype=np.float64),
    )


def _truth_of(scene: shards.ShardScene, where: str | None) -> shards.SceneTruth:
    if scene.truth is None:
        name = where or f"scene {scene.scene_id} (camera {scene.camera}, frame {scene.frame})"
        raise ValueError(
            f"{name}: no ground truth (the scene has no 'truth' group: a schema v1 shard, a GraspNet shard, "
            "or one written without it)"
        )
    return scene.truth


def object_meshes(scene: shards.ShardScene, where: str | None = None) -> dict[int, trimesh.Trimesh]:
    """The true object surfaces of a shard scene in the table frame, keyed by object id in scene order;
    tiled copies of one id (the cluttered set) are merged into one mesh.

    Args:
        scene: a scene read from a shard (``scene.truth`` set).
        where: how to name the scene in errors, e.g. ``f"{shard.path} scene {key}"``.

    Raises:
        ValueError: the scene has no ground truth.
    """
    truth = _truth_of(scene, where)
    parts: dict[int, list[trimesh.Trimesh]] = {}
    for oid, mid, scale, pose in zip(truth.object_ids, truth.mesh_ids, truth.scales, truth.poses):
        parts.setdefault(int(oid), []).append(posed_mesh(int(mid), scale, pose))
    return {oid: m[0] if len(m) == 1 else trimesh.util.concatenate(m) for oid, m in parts.items()}


def fixture_meshes(scene: shards.ShardScene, where: str | None = None) -> list[tuple[str, trimesh.Trimesh]]:
    """``(kind, box mesh)`` per fixture of a shard scene, in the table frame (the table top first).

    Raises:
        ValueError: the scene has no ground truth.
    """
    truth = _truth_of(scene, where)
    return [
        (kind, box_fixture(extents, pose))
        for kind, pose, extents in zip(truth.fixture_kinds, truth.fixture_poses, truth.fixture_extents)
    ]
