# SPDX-License-Identifier: Apache-2.0
"""The synthetic object library: 88 objects in Seen, Similar and Novel splits, built from meshes that ship
inside wheels (pybullet_data ``random_urdfs``, zlib licence) and procedural trimesh primitives.

- Seen (ids 0-39): 28 ``random_urdfs`` shapes, 6 boxes, 6 cylinders.
- Similar (ids 40-63): perturbed copies of Seen objects 0-23 (anisotropic scale: stretched / squashed).
- Novel (ids 64-87): shape families that never occur in Seen: capsules, ellipsoids, cones and tori.

Nothing is downloaded; a mesh is built the first time it is asked for and cached per process.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib

import numpy as np
import trimesh

from mofeas.errors import MofeasError

NUM_OBJECTS = 88
SPLIT_RANGES = {"seen": range(40), "similar": range(40, 64), "novel": range(64, 88)}
#: random_urdfs meshes are unit-sized; the URDFs scale them by 0.015 (largest dimension 9-15 cm).
RANDOM_URDF_SCALE = 0.015
#: random_urdfs shapes used for Seen objects 0-27 (all finite and watertight; 37 is not watertight, 168 has NaN).
RANDOM_URDF_IDS = tuple(i for i in range(29) if i != 37)[:28]
_LIBRARY_SEED = 20261214


class MeshError(MofeasError, ValueError):
    """A mesh that cannot be used: unreadable, empty, NaN vertices, not watertight."""


@dataclasses.dataclass(frozen=True)
class ObjectSpec:
    """How to build one library object."""

    object_id: int
    name: str
    split: str  # seen | similar | novel
    family: str  # random_urdf | box | cylinder | capsule | ellipsoid | cone | torus
    source: str  # mesh path relative to pybullet_data, or "procedural"
    params: tuple[float, ...] = ()  # family parameters (m)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)  # extra anisotropic scale (Similar objects)


def pybullet_data_dir() -> pathlib.Path:
    """The installed ``pybullet_data`` folder (``random_urdfs`` lives there)."""
    try:
        import pybullet_data
    except ImportError as e:  # pragma: no cover - pybullet is a test dependency
        raise MeshError(
            "pybullet_data is not installed: the Seen objects need pybullet's random_urdfs"
        ) from e
    return pathlib.Path(pybullet_data.getDataPath())


def random_urdf_path(index: int) -> pathlib.Path:
    """Path of ``random_urdfs/NNN/NNN.obj``."""
    return pybullet_data_dir() / "random_urdfs" / f"{index:03d}" / f"{index:03d}.obj"


def load_mesh_file(
    path: str | pathlib.Path, scale: float = 1.0, require_watertight: bool = True
) -> trimesh.Trimesh:
    """Loads a mesh file and checks it is usable.

    Raises:
        MeshError: the file is missing or unreadable, has no triangles, has non-finite vertices, or is not
            watertight (when required). The message names the file.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise MeshError(f"{path}: mesh file not found")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:
        raise MeshError(f"{path}: unreadable mesh ({type(e).__name__}: {e})") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise MeshError(f"{path}: mesh has no triangles")
    if not np.isfinite(mesh.vertices).all():
        bad = int(np.argwhere(~np.isfinite(mesh.vertices).all(axis=1))[0, 0])
        raise MeshError(f"{path}: vertex {bad} is not finite ({mesh.vertices[bad].tolist()})")
    mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices) * scale, faces=mesh.faces, process=True)
    return check_mesh(mesh, str(path), require_watertight)


def check_mesh(mesh: trimesh.Trimesh, name: str, require_watertight: bool = True) -> trimesh.Trimesh:
    """Checks vertices are finite, there are triangles and (optionally) the mesh is closed."""
    if len(mesh.faces) == 0:
        raise MeshError(f"{name}: mesh has no triangles")
    if not np.isfinite(mesh.vertices).all():
        raise MeshError(f"{name}: mesh has non-finite vertices")
    if require_watertight and not mesh.is_watertight:
        raise MeshError(
            f"{name}: mesh is not watertight (grasp contacts and collision need a closed surface)"
        )
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _library_specs() -> tuple[ObjectSpec, ...]:
    rng = np.random.default_rng(_LIBRARY_SEED)
    specs: list[ObjectSpec] = []
    oid = 0
    for idx in RANDOM_URDF_IDS:
        specs.append(
            ObjectSpec(
                oid, f"random_urdf_{idx:03d}", "seen", "random_urdf", f"random_urdfs/{idx:03d}/{idx:03d}.obj"
            )
        )
        oid += 1
    for _ in range(6):
        size = (rng.uniform(0.03, 0.065), rng.uniform(0.05, 0.11), rng.uniform(0.04, 0.12))
        specs.append(ObjectSpec(oid, f"box_{oid:02d}", "seen", "box", "procedural", tuple(size)))
        oid += 1
    for _ in range(6):
        specs.append(
            ObjectSpec(
                oid,
                f"cylinder_{oid:02d}",
                "seen",
                "cylinder",
                "procedural",
                (rng.uniform(0.018, 0.033), rng.uniform(0.05, 0.13)),
            )
        )
        oid += 1
    assert oid == 40
    for base in range(24):
        scale = rng.uniform(0.75, 1.3, size=3)
        scale[rng.integers(3)] = rng.choice([0.7, 1.35])  # one clearly stretched or squashed axis
        b = specs[base]
        specs.append(ObjectSpec(oid, f"{b.name}_var", "similar", b.family, b.source, b.params, tuple(scale)))
        oid += 1
    for family in ("capsule", "ellipsoid", "cone", "torus"):
        for _ in range(6):
            if family == "capsule":
                params = (rng.uniform(0.018, 0.03), rng.uniform(0.03, 0.08))
            elif family == "ellipsoid":
                params = (rng.uniform(0.02, 0.033), rng.uniform(0.03, 0.06), rng.uniform(0.02, 0.05))
            elif family == "cone":
                params = (rng.uniform(0.025, 0.045), rng.uniform(0.06, 0.12))
            else:
                params = (rng.uniform(0.03, 0.045), rng.uniform(0.009, 0.015))
            specs.append(ObjectSpec(oid, f"{family}_{oid:02d}", "novel", family, "procedural", params))
            oid += 1
    assert oid == NUM_OBJECTS
    return tuple(specs)


LIBRARY: tuple[ObjectSpec, ...] = _library_specs()


def object_ids_for_split(split: str) -> list[int]:
    """Object ids a scene of ``split`` draws from (train and seen scenes use Seen objects)."""
    key = {
        "train": "seen",
        "seen": "seen",
        "cluttered": "seen",
        "similar": "similar",
        "novel": "novel",
        "unseen": "novel",
    }.get(split)
    if key is None:
        raise ValueError(
            f"unknown split {split!r}; expected one of train, seen, similar, novel, cluttered, unseen"
        )
    return list(SPLIT_RANGES[key])


def _build(spec: ObjectSpec) -> trimesh.Trimesh:
    p = spec.params
    if spec.family == "random_urdf":
        mesh = load_mesh_file(pybullet_data_dir() / spec.source, RANDOM_URDF_SCALE)
    elif spec.family == "box":
        mesh = trimesh.creation.box(extents=p)
    elif spec.family == "cylinder":
        mesh = trimesh.creation.cylinder(radius=p[0], height=p[1], sections=32)
    elif spec.family == "capsule":
        mesh = trimesh.creation.capsule(radius=p[0], height=p[1], count=[16, 16])
    elif spec.family == "ellipsoid":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        mesh.apply_scale(p)
    elif spec.family == "cone":
        mesh = trimesh.creation.cone(radius=p[0], height=p[1], sections=32)
    elif spec.family == "torus":
        mesh = trimesh.creation.torus(
            major_radius=p[0], minor_radius=p[1], major_sections=32, minor_sections=16
        )
    else:
        raise MeshError(f"object {spec.object_id}: unknown family {spec.family!r}")
    if spec.scale != (1.0, 1.0, 1.0):
        mesh = mesh.copy()
        mesh.apply_scale(spec.scale)
    mesh = trimesh.Trimesh(
        vertices=mesh.vertices - mesh.bounding_box.centroid, faces=mesh.faces, process=True
    )
    return check_mesh(mesh, f"object {spec.object_id} ({spec.name})")


@functools.cache
def object_mesh(object_id: int) -> trimesh.Trimesh:
    """The mesh of library object ``object_id`` in its own frame (metres, bounding box centred). Cached."""
    if not 0 <= object_id < NUM_OBJECTS:
        raise ValueError(f"object id {object_id} outside [0, {NUM_OBJECTS})")
    return _build(LIBRARY[object_id])


@functools.cache
def stable_poses(object_id: int, min_probability: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """Stable resting poses of an object on a plane (trimesh quasi-static analysis; deterministic).

    Returns:
        (transforms [S, 4, 4], probabilities [S]); each transform puts the mesh on z = 0.
    """
    mesh = object_mesh(object_id)
    transforms, probs = trimesh.poses.compute_stable_poses(mesh, sigma=0.0, n_samples=1)
    keep = probs >= min_probability
    if not keep.any():
        keep = probs >= probs.max()
    transforms, probs = np.asarray(transforms)[keep], np.asarray(probs)[keep]
    # Only poses a parallel-jaw gripper can grasp from above: some horizontal extent must fit the 8 cm opening.
    ok = []
    for T in transforms:
        v = trimesh.transform_points(mesh.vertices, T)
        ok.append(min(np.ptp(v[:, 0]), np.ptp(v[:, 1])) < 0.075)
    ok = np.asarray(ok)
    if ok.any():
        transforms, probs = transforms[ok], probs[ok]
    return transforms, probs / probs.sum()
