# SPDX-License-Identifier: Apache-2.0
"""Scenes: objects in stable resting poses on a table in front of the Panda, without interpenetration
(trimesh stable poses + rejection sampling checked with FCL through trimesh), the two out-of-distribution
layouts (Cluttered: one scene tiled 3x; Unseen: the objects of 3 Novel scenes fused), and the structured
environment families of :mod:`mofeas.data.environments` (shelf, cabinet, bin, overhang, dense), whose
objects stand on the fixtures' supports and whose robot base pose is drawn per scene."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import trimesh

from mofeas.data import environments as env_mod
from mofeas.data import objects

#: Scene ids per split, as in GraspNet-1Billion. OOD scenes get ids from 1000 on.
SPLIT_SCENE_IDS = {
    "train": range(100),
    "seen": range(100, 130),
    "similar": range(130, 160),
    "novel": range(160, 190),
    "cluttered": range(1000, 1100),
    "unseen": range(2000, 2100),
}
SPLITS = tuple(SPLIT_SCENE_IDS)


@dataclasses.dataclass(frozen=True)
class SceneSettings:
    """Layout knobs (metres)."""

    objects_per_scene: int = 9
    #: half extents of the region object footprints must stay inside, around the scene centre
    region_half_x_m: float = 0.17
    region_half_y_m: float = 0.21
    #: table top half extents (the table surface is z = 0 of the table frame)
    table_half_x_m: float = 0.35
    table_half_y_m: float = 0.45
    table_thickness_m: float = 0.03
    min_clearance_m: float = 0.004
    max_placement_tries: int = 300
    #: a layout in which an object finds no free spot is re-drawn from scratch (same RNG stream) this often
    max_layout_attempts: int = 20
    #: T_table_base: the robot base sits this far behind the table centre (-x), facing +x, on the table plane.
    base_offset_x_m: float = 0.5
    tile_spacing_y_m: float = 0.45
    #: environment family (mofeas.data.environments.FAMILIES); tabletop is today's benchmark
    env: str = "tabletop"
    #: objects per scene of a structured family (None: the family's default, environments.DEFAULT_OBJECTS)
    family_objects: int | None = None
    #: where the robot base stands in a structured family, and in tabletop with ``tabletop_base_varies``
    base_range: env_mod.BaseRange = dataclasses.field(default_factory=env_mod.BaseRange)
    #: tabletop: draw the base per scene from ``base_range`` (its own RNG stream, so the layout is the same
    #: scene's); False keeps the paper's fixed base ``base_offset_x_m`` behind the table centre
    tabletop_base_varies: bool = False


@dataclasses.dataclass
class PlacedObject:
    object_id: int
    pose: np.ndarray  # [4, 4] object frame -> table frame
    mesh: trimesh.Trimesh  # in the table frame


@dataclasses.dataclass
class SynthScene:
    scene_id: int
    split: str
    objects: list[PlacedObject]
    table_half_x_m: float
    table_half_y_m: float
    table_thickness_m: float
    robot_base_pose: np.ndarray  # T_table_base
    #: centres of the object regions (one, or three when tiled), table frame
    region_centres: np.ndarray
    env: str = "tabletop"
    #: solid box fixtures beyond the table top (truth fixtures 1.., cloud ids FIXTURE_ID_BEGIN + 1..)
    fixtures: list = dataclasses.field(default_factory=list)
    #: camera targets: point, distance and elevation range (None: the tabletop's arc)
    view_centre: np.ndarray | None = None
    view_distance_m: float | None = None
    view_elevation_rad: tuple[float, float] | None = None
    #: a tiled scene (Cluttered): the y offsets of its copies; the cameras capture the copy at offset 0
    #: (``observed_tile``) and the captured cloud is tiled, as the paper tiles a captured scene
    tile_offsets_y: tuple[float, ...] = (0.0,)

    @property
    def object_ids(self) -> list[int]:
        return [o.object_id for o in self.objects]

    def table_mesh(self) -> trimesh.Trimesh:
        box = trimesh.creation.box(
            extents=(2 * self.table_half_x_m, 2 * self.table_half_y_m, self.table_thickness_m)
        )
        box.apply_translation((0.0, 0.0, -self.table_thickness_m / 2))
        return box


def observed_tile(scene: SynthScene) -> SynthScene:
    """What the cameras capture of ``scene``: the scene itself, or for a tiled scene its copy at offset 0 on
    its own stretch of table (the others are the captured cloud tiled, ``sensing.tile_cloud``).

    The paper's Cluttered set tiles one captured scene three times, so every copy carries the sensing noise of
    an ordinary capture. Capturing the whole 1.3 m-wide tiling at once would need the cameras 2.6x further
    away, with 4x the depth noise of every other split (issue 12: 3.4% spurious target blocks from it).
    """
    offsets = tuple(float(d) for d in scene.tile_offsets_y)
    if len(offsets) == 1:
        return scene
    if 0.0 not in offsets or len(scene.objects) % len(offsets):
        raise ValueError(f"scene {scene.scene_id}: tile offsets {offsets} do not describe its objects")
    per_tile = len(scene.objects) // len(offsets)
    k = offsets.index(0.0)
    spread = max(abs(d) for d in offsets)
    return dataclasses.replace(
        scene,
        objects=scene.objects[k * per_tile : (k + 1) * per_tile],
        table_half_y_m=scene.table_half_y_m - spread,
        region_centres=np.zeros((1, 2)),
        tile_offsets_y=(0.0,),
    )


def robot_base_pose(settings: SceneSettings) -> np.ndarray:
    """T_table_base: base behind the table centre by ``base_offset_x_m``, same orientation as the table."""
    pose = np.eye(4)
    pose[0, 3] = -settings.base_offset_x_m
    return pose


def validate_settings(settings: SceneSettings) -> None:
    """Raises ValueError naming the setting: an unknown family, a bad object count, a base range that puts
    the robot on the table (and so into its fixtures)."""
    env_mod.check_family(settings.env)
    if settings.objects_per_scene < 1:
        raise ValueError(
            f"objects_per_scene must be >= 1 (an empty scene has nothing to grasp), got "
            f"{settings.objects_per_scene}"
        )
    if settings.family_objects is not None and not 1 <= settings.family_objects <= 24:
        raise ValueError(
            f"objects per scene of the {settings.env} family must be in [1, 24] (a split offers 24 or more "
            f"objects), got {settings.family_objects}"
        )
    if settings.env != "tabletop" or settings.tabletop_base_varies:
        settings.base_range.validate(settings.table_half_x_m)


def scene_seed(seed: int, split: str, scene_id: int, stream: str) -> np.random.Generator:
    """An independent RNG for one (run seed, split, scene, purpose) so scenes can be built in any order."""
    words = [seed & 0xFFFFFFFF, scene_id, SPLITS.index(split) if split in SPLITS else 99]
    words += [ord(c) for c in stream]
    return np.random.default_rng(np.random.SeedSequence(words))


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def place_objects(
    object_ids: list[int],
    rng: np.random.Generator,
    settings: SceneSettings,
    centre_xy=(0.0, 0.0),
    half_xy=None,
) -> list[PlacedObject]:
    """Places objects one by one in random stable poses; each must keep ``min_clearance_m`` to the others.

    When an object finds no free spot in ``max_placement_tries`` draws, the whole layout is re-drawn (the RNG
    stream continues, so the result stays deterministic), up to ``max_layout_attempts`` layouts.

    Raises:
        ValueError: an object larger than the placement region, or no layout found.
    """
    for _ in range(settings.max_layout_attempts):
        placed = _place_once(object_ids, rng, settings, centre_xy, half_xy)
        if placed is not None:
            return placed
    raise ValueError(
        f"could not place objects {list(object_ids)}: {settings.max_layout_attempts} layouts of "
        f"{settings.max_placement_tries} tries per object each left an object without a free spot"
    )


def _place_once(object_ids, rng, settings: SceneSettings, centre_xy, half_xy) -> list[PlacedObject] | None:
    """One layout attempt; ``None`` when some object found no free spot."""
    hx, hy = half_xy if half_xy is not None else (settings.region_half_x_m, settings.region_half_y_m)
    manager = trimesh.collision.CollisionManager()
    placed: list[PlacedObject] = []
    for oid in object_ids:
        mesh0 = objects.object_mesh(oid)
        transforms, probs = objects.stable_poses(oid)
        for _ in range(settings.max_placement_tries):
            T_rest = transforms[rng.choice(len(probs), p=probs)]
            T = _rot_z(rng.uniform(-np.pi, np.pi)) @ T_rest
            v = trimesh.transform_points(mesh0.vertices, T)
            lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
            half = (hi - lo) / 2
            if half[0] > hx or half[1] > hy:
                break
            cx = rng.uniform(-hx + half[0], hx - half[0]) + centre_xy[0] - (lo[0] + hi[0]) / 2
            cy = rng.uniform(-hy + half[1], hy - half[1]) + centre_xy[1] - (lo[1] + hi[1]) / 2
            T = T.copy()
            T[0, 3] += cx
            T[1, 3] += cy
            T[2, 3] -= v[:, 2].min()  # rest exactly on z = 0
            mesh = mesh0.copy()
            mesh.apply_transform(T)
            if placed and manager.min_distance_single(mesh) < settings.min_clearance_m:
                continue
            manager.add_object(f"o{len(placed)}", mesh)
            placed.append(PlacedObject(oid, T, mesh))
            break
        else:
            return None
        if not placed or placed[-1].object_id != oid:
            raise ValueError(f"object {oid} does not fit the placement region")
    return placed


def choose_objects(split: str, rng: np.random.Generator, count: int, exclude=()) -> list[int]:
    pool = [i for i in objects.object_ids_for_split(split) if i not in set(exclude)]
    if count > len(pool):
        raise ValueError(f"{count} objects requested but split {split!r} offers {len(pool)}")
    return sorted(int(i) for i in rng.choice(pool, size=count, replace=False))


def _num_objects(rng, settings: SceneSettings) -> int:
    n = settings.objects_per_scene
    return int(max(1, n + rng.integers(-1, 2))) if n >= 4 else n


def build_scene(
    split: str, scene_id: int, seed: int, settings: SceneSettings = SceneSettings()
) -> SynthScene:
    """Builds one scene of ``split`` (train, seen, similar, novel, cluttered, unseen).

    Raises:
        ValueError: unknown split, or a layout that cannot be placed.
    """
    if split not in SPLIT_SCENE_IDS:
        raise ValueError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
    validate_settings(settings)
    if settings.env != "tabletop":
        return build_structured_scene(split, scene_id, seed, settings)
    rng = scene_seed(seed, split, scene_id, "layout")
    if settings.tabletop_base_varies:
        base = settings.base_range.sample(scene_seed(seed, split, scene_id, "base-tabletop"))
    else:
        base = robot_base_pose(settings)
    if split == "cluttered":
        # One held-out Seen scene, tiled three times along the workspace (y): ~27 objects.
        ids = choose_objects("seen", rng, _num_objects(rng, settings))
        tile = place_objects(ids, rng, settings)
        placed = []
        offsets = (-settings.tile_spacing_y_m, 0.0, settings.tile_spacing_y_m)
        for dy in offsets:
            for o in tile:
                T = o.pose.copy()
                T[1, 3] += dy
                mesh = o.mesh.copy()
                mesh.apply_translation((0.0, dy, 0.0))
                placed.append(PlacedObject(o.object_id, T, mesh))
        half_y = settings.tile_spacing_y_m + settings.region_half_y_m + 0.08
        centres = np.array([[0.0, dy] for dy in offsets])
        return SynthScene(
            scene_id,
            split,
            placed,
            settings.table_half_x_m,
            max(settings.table_half_y_m, half_y),
            settings.table_thickness_m,
            base,
            centres,
            tile_offsets_y=offsets,
        )
    if split == "unseen":
        # The objects of three Novel scenes (disjoint object sets), fused onto one wider table.
        # Paper: 19-20 objects. Scaled down proportionally for small presets.
        total = (
            19 + int(rng.integers(0, 2))
            if settings.objects_per_scene >= 9
            else 2 * settings.objects_per_scene
        )
        counts = [total // 3 + (1 if k < total % 3 else 0) for k in range(3)]
        ids: list[int] = []
        for count in counts:  # three Novel scenes with disjoint object sets
            ids += choose_objects("novel", rng, count, exclude=ids)
        hy = settings.region_half_y_m * 1.9
        placed = place_objects(sorted(ids), rng, settings, half_xy=(settings.region_half_x_m, hy))
        return SynthScene(
            scene_id,
            split,
            placed,
            settings.table_half_x_m,
            max(settings.table_half_y_m, hy + 0.1),
            settings.table_thickness_m,
            base,
            np.zeros((1, 2)),
        )
    ids = choose_objects(split, rng, _num_objects(rng, settings))
    placed = place_objects(ids, rng, settings)
    return SynthScene(
        scene_id,
        split,
        placed,
        settings.table_half_x_m,
        settings.table_half_y_m,
        settings.table_thickness_m,
        base,
        np.zeros((1, 2)),
    )


# ---------------------------------------------------------------------------------------------------------
# structured families

#: Splits a structured family offers (the OOD tilings are tabletop constructions).
FAMILY_SPLITS = ("train", "seen", "similar", "novel")


@functools.cache
def _pose_heights(oid: int) -> np.ndarray:
    """Height of object ``oid`` in each of its stable poses (``objects.stable_poses`` order)."""
    transforms, _ = objects.stable_poses(oid)
    v0 = objects.object_mesh(oid).vertices
    return np.array([np.ptp(trimesh.transform_points(v0, T)[:, 2]) for T in transforms])


def _resting(oid: int, max_height: float):
    """Stable poses of object ``oid`` no taller than ``max_height`` and their renormalised probabilities."""
    transforms, probs = objects.stable_poses(oid)
    ok = _pose_heights(oid) <= max_height
    if not ok.any():
        return None, None
    return transforms[ok], probs[ok] / probs[ok].sum()


def place_on_supports(
    object_ids: list[int], layout: env_mod.Layout, rng: np.random.Generator, settings: SceneSettings
) -> list[PlacedObject] | None:
    """One attempt at placing ``object_ids`` (in order, ``support.count`` per support) on the layout's
    supports, clear of the fixtures and of each other by ``min_clearance_m``; an object on a fixture board
    rests ``REST_LIFT_M`` above it. ``None`` when some object found no free spot."""
    fixture_meshes = [f.mesh() for f in layout.fixtures]
    managers, sizes = [], []
    for s in layout.supports:  # each support's manager leaves out the board the object rests on
        m = trimesh.collision.CollisionManager()
        for j, mesh in enumerate(fixture_meshes):
            if j != s.board:
                m.add_object(f"f{j}", mesh)
        managers.append(m)
        sizes.append(len(fixture_meshes) - (s.board is not None))
    placed: list[PlacedObject] = []
    todo = iter(object_ids)
    for si, s in enumerate(layout.supports):
        hx, hy = s.half_xy
        lift = env_mod.REST_LIFT_M if s.board is not None else 0.0
        for _ in range(s.count):
            oid = next(todo)
            mesh0 = objects.object_mesh(oid)
            transforms, probs = _resting(oid, s.max_height_m)
            if transforms is None:
                return None
            for _ in range(settings.max_placement_tries):
                T = _rot_z(rng.uniform(-np.pi, np.pi)) @ transforms[rng.choice(len(probs), p=probs)]
                v = trimesh.transform_points(mesh0.vertices, T)
                lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
                half = (hi - lo) / 2
                if half[0] > hx or half[1] > hy:
                    continue
                c = np.array(
                    [rng.uniform(-hx + half[0], hx - half[0]), rng.uniform(-hy + half[1], hy - half[1])]
                )
                if s.wall_bias > 0 and rng.random() < s.wall_bias:
                    # against a wall (one axis snapped to the region's edge) or into a corner (both)
                    gap = settings.min_clearance_m + 0.0005
                    axes = [int(rng.integers(0, 2))] if rng.random() < 0.5 else [0, 1]
                    for a in axes:
                        c[a] = (s.half_xy[a] - half[a] - gap) * (1 if rng.random() < 0.5 else -1)
                T = T.copy()
                T[0, 3] += c[0] - (lo[0] + hi[0]) / 2
                T[1, 3] += c[1] - (lo[1] + hi[1]) / 2
                T[2, 3] += lift - v[:, 2].min()
                T = s.frame @ T
                mesh = mesh0.copy()
                mesh.apply_transform(T)
                if sizes[si] and managers[si].min_distance_single(mesh) < settings.min_clearance_m:
                    continue
                for k, m in enumerate(managers):
                    m.add_object(f"o{len(placed)}", mesh)
                    sizes[k] += 1
                placed.append(PlacedObject(oid, T, mesh))
                break
            else:
                return None
    return placed


def _home_is_clear(fixtures: list, base: np.ndarray) -> bool:
    """The robot at home (mofeas.HOME) is collision-free against the fixtures' surfaces (1 cm points, the
    labeller's octree), so the planner's start state is valid."""
    if not fixtures:
        return True
    import mofeas
    from mofeas import _core

    pts = np.concatenate([_surface_points(f.mesh(), 0.008) for f in fixtures])
    inv = np.linalg.inv(base)
    pts = pts @ inv[:3, :3].T + inv[:3, 3]
    checker = _core.CollisionChecker(mofeas.load_panda(), _core.Scene.from_points(pts, resolution_m=0.01))
    return bool(checker.is_valid(mofeas.HOME))


def _surface_points(mesh: trimesh.Trimesh, spacing: float) -> np.ndarray:
    """Points on a box mesh's faces, at most ``spacing`` apart (a grid per face, corners included)."""
    out = []
    for tri in mesh.triangles:
        a, b, c = tri
        n = max(2, int(np.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a)) / spacing)) + 1)
        u, w = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
        keep = (u + w) <= 1 + 1e-9
        out.append(a + u[keep, None] * (b - a) + w[keep, None] * (c - a))
    return np.concatenate(out)


def build_structured_scene(split: str, scene_id: int, seed: int, settings: SceneSettings) -> SynthScene:
    """One scene of a structured family: fixtures (re-drawn until they fit the table), objects chosen from
    the split that fit the supports, placed on them, and a base pose from ``settings.base_range`` whose home
    configuration is clear of the fixtures (re-drawn from its own stream otherwise).

    Raises:
        ValueError: a split the family does not offer, or no layout / base pose found.
    """
    env = settings.env
    if split not in FAMILY_SPLITS:
        raise ValueError(
            f"split {split!r} is a tabletop construction; the {env} family offers {', '.join(FAMILY_SPLITS)}"
        )
    rng = scene_seed(seed, split, scene_id, f"layout-{env}")
    count = settings.family_objects or env_mod.DEFAULT_OBJECTS[env]
    for _ in range(settings.max_layout_attempts):
        layout = env_mod.build_layout(env, rng, count, settings.table_half_x_m, settings.table_half_y_m)
        lowest = min(s.max_height_m for s in layout.supports)
        pool = [i for i in objects.object_ids_for_split(split) if _resting(int(i), lowest)[0] is not None]
        if len(pool) < count:
            continue
        ids = [int(i) for i in rng.choice(pool, size=count, replace=False)]
        placed = place_on_supports(ids, layout, rng, settings)
        if placed is not None:
            break
    else:
        raise ValueError(
            f"{env} scene {scene_id} of split {split!r}: {settings.max_layout_attempts} layouts left an object "
            "without a free spot"
        )
    base_rng = scene_seed(seed, split, scene_id, f"base-{env}")
    for _ in range(50):
        base = settings.base_range.sample(base_rng)
        if _home_is_clear(layout.fixtures, base):
            break
    else:
        raise ValueError(
            f"{env} scene {scene_id} of split {split!r}: no base pose in 50 draws leaves home clear"
        )
    centres = np.array([s.frame[:2, 3] for s in layout.supports])
    return SynthScene(
        scene_id,
        split,
        placed,
        settings.table_half_x_m,
        settings.table_half_y_m,
        settings.table_thickness_m,
        base,
        centres,
        env=env,
        fixtures=list(layout.fixtures),
        view_centre=layout.view_centre,
        view_distance_m=layout.view_distance_m,
        view_elevation_rad=layout.view_elevation_rad,
    )
