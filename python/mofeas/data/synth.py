# SPDX-License-Identifier: Apache-2.0
"""The synthetic GraspNet-style benchmark generator.

Per scene: a layout (``scenes``), 2 cameras x K frames of simulated depth aligned by registration
(``sensing``), antipodal grasps per object (``grasps``), and one shard file
``<out>/<split>/scene_NNNN.h5`` holding one cloud per (camera, frame) with up to 20 grasps per visible object
and the scene's ground truth (library mesh, scale and pose per object, the table box; ``truth``).
A finished scene's shard exists only once complete (temp file + rename), so a rerun skips it (resumable).
Every random choice comes from an RNG derived from (seed, split, scene id), so the output does not depend
on the worker count or scene order.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import time

import numpy as np

from mofeas import grasp as grasp_rule
from mofeas.data import environments, sensing
from mofeas.data import grasps as grasp_mod
from mofeas.data import scenes as scene_mod
from mofeas.data import truth as truth_mod
from mofeas.io import shards

PRESETS = ("full", "small")
#: Paper sizes (scenes per split) for the full preset; the small preset uses 2 per split.
FULL_SCENES = {"train": 100, "seen": 30, "similar": 30, "novel": 30, "cluttered": 1, "unseen": 1}
SMALL_SCENES = {"train": 2, "seen": 1, "similar": 1, "novel": 1, "cluttered": 1, "unseen": 1}


@dataclasses.dataclass(frozen=True)
class SynthSettings:
    scene: scene_mod.SceneSettings = dataclasses.field(default_factory=scene_mod.SceneSettings)
    sensing: sensing.SensingSettings = dataclasses.field(default_factory=sensing.SensingSettings)
    grasps: grasp_mod.GraspSettings = dataclasses.field(default_factory=grasp_mod.GraspSettings)
    cameras: tuple[str, ...] = ("realsense", "kinect")
    #: a grasp belongs to a cloud when its point t is this close to the object's points
    visibility_radius_m: float = 0.01
    grasp_rounds: int = 3

    @staticmethod
    def preset(name: str, **overrides) -> SynthSettings:
        """``full`` (paper sizes: K = 40, 9 objects) or ``small`` (demo/tests: K = 2, 5 objects, small images)."""
        if name == "full":
            s = SynthSettings(
                scene_mod.SceneSettings(),
                sensing.SensingSettings(),
                grasp_mod.GraspSettings(
                    surface_samples=400, approach_angles=12, max_candidates_per_object=1500
                ),
            )
        elif name == "small":
            s = SynthSettings(
                scene_mod.SceneSettings(objects_per_scene=5),
                sensing.SensingSettings(
                    frames=2, image_width=256, frames_per_cloud=2, ransac_iterations=400, voxel_m=0.005
                ),
                grasp_mod.GraspSettings(
                    surface_samples=150, approach_angles=8, max_candidates_per_object=400
                ),
            )
        else:
            raise ValueError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}")
        scene_over = {
            k: v for k, v in overrides.items() if k in {f.name for f in dataclasses.fields(s.scene)}
        }
        sens_over = {
            k: v for k, v in overrides.items() if k in {f.name for f in dataclasses.fields(s.sensing)}
        }
        grasp_over = {
            k: v for k, v in overrides.items() if k in {f.name for f in dataclasses.fields(s.grasps)}
        }
        unknown = set(overrides) - set(scene_over) - set(sens_over) - set(grasp_over)
        if unknown:
            raise ValueError(f"unknown settings {sorted(unknown)}")
        return SynthSettings(
            dataclasses.replace(s.scene, **scene_over),
            dataclasses.replace(s.sensing, **sens_over),
            dataclasses.replace(s.grasps, **grasp_over),
            s.cameras,
            s.visibility_radius_m,
            s.grasp_rounds,
        )


@dataclasses.dataclass
class SceneResult:
    scene: scene_mod.Scene
    clouds: list[shards.ShardScene]
    frames: dict[str, list[sensing.SensedFrame]]
    candidates: dict[int, grasp_mod.GraspCandidates]  # per placed-object index
    timings: sensing.Timings


def camera_model(name: str, width: int) -> sensing.CameraModel:
    if name == "realsense":
        return sensing.realsense(width)
    if name == "kinect":
        return sensing.kinect(width)
    raise ValueError(f"unknown camera {name!r}")


def scene_ids_for(split: str, count: int | None = None, preset: str = "full") -> list[int]:
    """The first ``count`` scene ids of ``split`` (default: the preset's size)."""
    if split not in scene_mod.SPLIT_SCENE_IDS:
        raise ValueError(f"unknown split {split!r}; expected one of {', '.join(scene_mod.SPLITS)}")
    ids = scene_mod.SPLIT_SCENE_IDS[split]
    if count is None:
        count = (FULL_SCENES if preset == "full" else SMALL_SCENES)[split]
    if not 0 < count <= len(ids):
        raise ValueError(f"split {split!r} has {len(ids)} scene ids; cannot make {count} scenes")
    return list(ids[:count])


def generate_scene(split: str, scene_id: int, seed: int, settings: SynthSettings) -> SceneResult:
    """Builds one scene: layout, sensing + registration, grasps, per-(camera, frame) clouds with grasps."""
    timings = sensing.Timings()
    t0 = time.perf_counter()
    scene = scene_mod.build_scene(split, scene_id, seed, settings.scene)
    if not scene.objects:
        raise ValueError(f"scene {scene_id} of split {split!r} is empty")
    truth = truth_mod.scene_truth(scene)  # checked: the posed library meshes are the layout's meshes
    timings.layout_s += time.perf_counter() - t0

    view = scene_mod.observed_tile(scene)  # the scene itself, or the captured copy of a tiled one
    renderer = sensing.SceneRenderer(view)
    frames: dict[str, list[sensing.SensedFrame]] = {}
    for ci, cam_name in enumerate(settings.cameras):
        rng = scene_mod.scene_seed(seed, split, scene_id, f"sensing-{cam_name}")
        cam = camera_model(cam_name, settings.sensing.image_width)
        frames[cam_name] = sensing.sense_camera(renderer, cam, ci, settings.sensing, rng, timings)

    t0 = time.perf_counter()
    # grasps are collision-free against the objects and the fixtures (a hand inside a shelf board is not a
    # grasp candidate, as GraspNet's collision-free grasps are not)
    collider = grasp_mod.SceneCollider([o.mesh for o in scene.objects] + [f.mesh() for f in scene.fixtures])
    fixtures = grasp_mod.SceneCollider([f.mesh() for f in scene.fixtures]) if scene.fixtures else None
    corridor = environments.approach_standoffs(settings.scene.env, grasp_rule.PREGRASP_STANDOFF_M)
    candidates = {}
    for k, obj in enumerate(scene.objects):
        rng = scene_mod.scene_seed(seed, split, scene_id, f"grasps-{k}")
        found = []
        for _ in range(settings.grasp_rounds):  # sample more while an object has few collision-free grasps
            cands = grasp_mod.sample_antipodal(obj.mesh, obj.object_id, rng, settings.grasps)
            cands = grasp_mod.collision_free(cands, collider, settings.grasps, rng)
            if fixtures is not None:  # the hand clears the fixtures along its approach corridor
                cands = grasp_mod.approach_clear(cands, fixtures, settings.grasps, corridor)
            found.append(cands)
            if sum(len(c) for c in found) >= 3 * settings.grasps.per_object:
                break
        candidates[k] = grasp_mod.GraspCandidates.concatenate(found)
    timings.grasps_s += time.perf_counter() - t0

    t0 = time.perf_counter()
    clouds = []
    plane = np.array([0.0, 0.0, 1.0, 0.0])
    for cam_name in settings.cameras:
        cam_frames = frames[cam_name]
        for f in range(len(cam_frames)):
            pts, ids = sensing.fuse_window(
                cam_frames,
                f,
                settings.sensing.frames_per_cloud,
                settings.sensing.voxel_m,
                view,
                settings.sensing.table_voxel_m,
            )
            pts, ids = sensing.tile_cloud(pts, ids, scene.tile_offsets_y, settings.sensing.table_voxel_m)
            grasp_arrays = _grasps_for_cloud(pts, ids, scene, candidates, settings)
            clouds.append(
                shards.ShardScene(
                    scene_id=scene_id,
                    camera=cam_name,
                    frame=f,
                    points=pts,
                    object_ids=ids,
                    segmentation=shards.segmentation_of(ids),
                    robot_base_pose=scene.robot_base_pose,
                    table_plane=plane,
                    grasps=grasp_arrays,
                    truth=truth,
                )
            )
    timings.merging_s += time.perf_counter() - t0
    return SceneResult(scene, clouds, frames, candidates, timings)


def _grasps_for_cloud(pts, ids, scene, candidates, settings: SynthSettings) -> np.ndarray:
    """Up to ``per_object`` quality-diverse grasps per object whose grasp point is seen in this cloud."""
    from scipy.spatial import cKDTree

    out = []
    for k, obj in enumerate(scene.objects):
        cands = candidates[k]
        if len(cands) == 0:
            continue
        mask = ids == obj.object_id
        if not mask.any():
            continue
        tree = cKDTree(pts[mask].astype(np.float64))
        d, _ = tree.query(cands.translation, k=1, distance_upper_bound=settings.visibility_radius_m)
        visible = cands.subset(np.flatnonzero(np.isfinite(d)))
        if len(visible) == 0:
            continue
        # Tiled copies share an object id; they split the per-object budget.
        copies = sum(1 for o in scene.objects if o.object_id == obj.object_id)
        limit = (
            int(np.ceil(settings.grasps.per_object / copies)) if copies > 1 else settings.grasps.per_object
        )
        sel = grasp_mod.select_diverse(visible, settings.grasps, limit=limit)
        out.append(visible.subset(sel).to_array())
    if not out:
        return np.zeros((0, shards.GRASP_ARRAY_LEN), np.float32)
    return np.concatenate(out)


def shard_path(out_dir: os.PathLike | str, split: str, scene_id: int) -> pathlib.Path:
    return pathlib.Path(out_dir) / split / f"scene_{scene_id:04d}.h5"


def generator_string(seed: int, preset: str, env: str = "tabletop", base_varies: bool = False) -> str:
    from mofeas import __version__

    family = "" if env == "tabletop" else f" env={env} layout={environments.LAYOUT_REVISION[env]}"
    base = " base=varied" if env == "tabletop" and base_varies else ""
    return f"mofeas {__version__} synth preset={preset} seed={seed}{family}{base}"


def _generator_fields(generator: str) -> dict:
    """``preset``, ``seed``, ``env``, ``base`` and ``layout`` (the family's revision) of a generator string (the
    version is left out: a rerun after an upgrade still resumes)."""
    fields = dict(w.split("=", 1) for w in generator.split() if "=" in w)
    fields.setdefault("env", "tabletop")
    fields.setdefault("base", "varied" if fields["env"] != "tabletop" else "fixed")
    fields.setdefault("layout", "1")  # shards written before layout revisions were recorded
    return fields


def write_scene(
    split: str,
    scene_id: int,
    seed: int,
    out_dir: os.PathLike | str,
    preset: str = "full",
    overrides: dict | None = None,
) -> dict:
    """Generates and writes one scene shard unless it already exists. Returns a summary dict."""
    path = shard_path(out_dir, split, scene_id)
    settings = SynthSettings.preset(preset, **(overrides or {}))
    generator = generator_string(seed, preset, settings.scene.env, settings.scene.tabletop_base_varies)
    if path.exists():
        _check_resumable(path, generator)
        return {"scene_id": scene_id, "path": str(path), "skipped": True}
    result = generate_scene(split, scene_id, seed, settings)
    t0 = time.perf_counter()
    shards.write_shard(path, result.clouds, split=split, source="synthetic", generator=generator)
    result.timings.writing_s += time.perf_counter() - t0
    return {
        "scene_id": scene_id,
        "path": str(path),
        "skipped": False,
        "objects": len(result.scene.objects),
        "clouds": len(result.clouds),
        "points": int(sum(len(c.points) for c in result.clouds)),
        "grasps": int(sum(len(c.grasps) for c in result.clouds)),
        "frames_rejected": int(sum(not f.registered for fl in result.frames.values() for f in fl)),
        "timings": dataclasses.asdict(result.timings),
    }


def check_resumable(
    split: str,
    scene_ids,
    seed: int,
    out_dir: os.PathLike | str,
    preset: str = "full",
    overrides: dict | None = None,
) -> None:
    """Raises ValueError, before anything is written, if a shard this run would skip was made by another run
    (another family, preset, seed or base rule)."""
    settings = SynthSettings.preset(preset, **(overrides or {}))
    generator = generator_string(seed, preset, settings.scene.env, settings.scene.tabletop_base_varies)
    for scene_id in scene_ids:
        path = shard_path(out_dir, split, scene_id)
        if path.exists():
            _check_resumable(path, generator)


def _check_resumable(path: pathlib.Path, generator: str) -> None:
    """A finished shard may be skipped only when the same family, preset and seed made it; anything else
    (another ``--env`` into the same folder, say) would silently mix benchmarks."""
    try:
        found = shards.read_shard_header(path).generator
    except shards.ShardError as e:
        raise ValueError(f"{e}; remove it to regenerate") from e
    want, have = _generator_fields(generator), _generator_fields(found)
    diff = {
        k: (have.get(k), want[k])
        for k in ("preset", "seed", "env", "base", "layout")
        if have.get(k) != want[k]
    }
    if diff:
        what = ", ".join(f"{k} {h!r} (asked: {w!r})" for k, (h, w) in diff.items())
        raise ValueError(
            f"{path}: already written by another run ({what}); use another --out or remove the folder"
        )


def _worker_init() -> None:
    # Several worker processes share the cores: keep each one's OpenMP pool to one thread.
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _worker(job):
    return write_scene(*job)


def generate_split(
    split: str,
    scene_ids: list[int],
    seed: int,
    out_dir: os.PathLike | str,
    preset: str = "full",
    workers: int = 2,
    overrides: dict | None = None,
    progress: bool = True,
) -> list[dict]:
    """Writes one shard per scene, in parallel over scenes, skipping scenes whose shard already exists."""
    from tqdm import tqdm

    SynthSettings.preset(preset, **(overrides or {}))  # fail fast on bad settings
    jobs = [(split, sid, seed, str(out_dir), preset, overrides) for sid in scene_ids]
    results = []
    bar = tqdm(total=len(jobs), desc=f"synth {split}", unit="scene", disable=not progress)
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            results.append(_worker(job))
            bar.update(1)
    else:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        with ctx.Pool(min(workers, len(jobs)), initializer=_worker_init) as pool:
            for r in pool.imap_unordered(_worker, jobs):
                results.append(r)
                bar.update(1)
    bar.close()
    return sorted(results, key=lambda r: r["scene_id"])
