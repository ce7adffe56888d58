# SPDX-License-Identifier: Apache-2.0
"""Structured environment families (issue 14): fixtures the arm must reach into, under or around.

``tabletop`` is today's benchmark (no fixture). The others put solid box fixtures on the table top:

- ``shelf``: a bookcase of 2-4 levels with back and side walls and a top board, opening toward the robot;
  on 80% of shelves every level board carries a front lip (a rail 5-9 cm high) that the hand must
  pass over. Objects stand on every level.
- ``cabinet``: a grid of cubbies (2-3 columns, 1-2 rows) with dividers; 80% of cubbies have a door hinged at
  their front edge, left partly closed (15-45 degrees open). Objects stand in every cubby.
- ``bin``: one or two deep open-top boxes (walls 24-32 cm) with objects inside, many pushed against a wall
  or into a corner.
- ``overhang``: a plate on two legs across the table near the robot, 20-30 cm above it; three in four objects
  stand behind it (the arm passes under or over the plate), the others under it.
- ``dense``: 20 or more objects packed on the tabletop (no fixture).

Every fixture is one solid box (watertight; ``mofeas.data.truth.box_fixture``), stored in the shard's
``truth`` group after the table top, and rendered into the clouds with object id
``FIXTURE_ID_BEGIN + j`` (fixture ``j`` of the truth group) and segmentation class ``2``. A family's layout
is built in the family's own frame (x away from the robot, opening at small x), turned by a small yaw and
shifted on the table; the robot base pose is drawn per scene from :class:`BaseRange`.

Every draw comes from the scene's layout RNG; a layout whose fixtures leave the table, or whose objects find
no free spot, is re-drawn from the same stream (deterministic).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import trimesh

#: Environment families of ``mofeas synth --env``; ``tabletop`` is the default.
FAMILIES = ("tabletop", "shelf", "cabinet", "bin", "overhang", "dense")
#: Families with fixtures (``dense`` and ``tabletop`` have none).
STRUCTURED = ("shelf", "cabinet", "bin", "overhang")
#: Radius (m) of the Panda base's footprint (link 0 spans about 0.11 m from the base origin in x and y).
BASE_FOOTPRINT_M = 0.12
#: Lift (m) of an object resting on a fixture board: FCL reports exactly touching solids as intersecting.
REST_LIFT_M = 5e-4


def check_family(env: str) -> str:
    if env not in FAMILIES:
        raise ValueError(f"unknown environment family {env!r}; expected one of {', '.join(FAMILIES)}")
    return env


@dataclasses.dataclass(frozen=True)
class BaseRange:
    """Where the robot base may stand, in the table frame: x (behind the table's near edge), y, and yaw
    about z (0 faces +x, across the table). A real cell bolts the arm within a few centimetres and degrees
    of a nominal pose; these ranges are that spread."""

    x_m: tuple[float, float] = (-0.58, -0.47)
    y_m: tuple[float, float] = (-0.10, 0.10)
    yaw_rad: tuple[float, float] = (-0.25, 0.25)

    def validate(self, table_half_x_m: float) -> None:
        """Raises ValueError for an empty or reversed range, or one whose base footprint reaches the table
        (every fixture stands on the table, so a base clear of the table is clear of every fixture)."""
        for name, (lo, hi) in (("x_m", self.x_m), ("y_m", self.y_m), ("yaw_rad", self.yaw_rad)):
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ValueError(f"base range {name} = ({lo}, {hi}) must be finite with min <= max")
        if self.x_m[1] + BASE_FOOTPRINT_M > -table_half_x_m + 1e-9:
            raise ValueError(
                f"base range x_m = {self.x_m}: a base at x = {self.x_m[1]} m puts the robot's "
                f"{BASE_FOOTPRINT_M} m footprint inside the table (near edge at x = {-table_half_x_m} m) and its "
                f"fixtures; the largest x allowed is {-table_half_x_m - BASE_FOOTPRINT_M:.3f} m"
            )
        if not -np.pi / 2 <= self.yaw_rad[0] <= self.yaw_rad[1] <= np.pi / 2:
            raise ValueError(
                f"base range yaw_rad = {self.yaw_rad} must lie in [-pi/2, pi/2] (facing the table)"
            )

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        x, y, yaw = (rng.uniform(*r) for r in (self.x_m, self.y_m, self.yaw_rad))
        T = rot_z(yaw)
        T[0, 3], T[1, 3] = x, y
        return T


@dataclasses.dataclass(frozen=True)
class Fixture:
    """One solid box: ``extents`` (edge lengths) centred at ``pose`` (table frame), of ``kind``."""

    kind: str
    pose: np.ndarray
    extents: np.ndarray

    def mesh(self) -> trimesh.Trimesh:
        """The solid box (``truth.box_fixture``, as the truth group is read back); built once per fixture,
        and shared, so callers must not modify it."""
        return self._mesh

    @functools.cached_property
    def _mesh(self) -> trimesh.Trimesh:
        from mofeas.data.truth import box_fixture

        return box_fixture(self.extents, self.pose)


@dataclasses.dataclass(frozen=True)
class Support:
    """A rectangle objects stand on: ``frame`` (table frame; z up, origin at the rectangle's centre on the
    surface), half extents along its x and y, the free height above it, the fixture it rests on (index into
    the layout's fixtures; None for the table top) and how many objects it gets. ``wall_bias``: the share of
    its objects pushed against a wall or into a corner of the rectangle."""

    frame: np.ndarray
    half_xy: tuple[float, float]
    max_height_m: float
    board: int | None
    count: int
    wall_bias: float = 0.0


@dataclasses.dataclass(frozen=True)
class Layout:
    fixtures: list[Fixture]
    supports: list[Support]
    #: cameras look at this point (table frame), from this far, at these elevations
    view_centre: np.ndarray
    view_distance_m: float | None = None
    view_elevation_rad: tuple[float, float] | None = None


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _box(kind: str, lo, hi) -> Fixture:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pose = np.eye(4)
    pose[:3, 3] = (lo + hi) / 2
    return Fixture(kind, pose, hi - lo)


def _support(x_lo, x_hi, y_lo, y_hi, z, max_height, board, count, wall_bias=0.0) -> Support:
    frame = np.eye(4)
    frame[:3, 3] = ((x_lo + x_hi) / 2, (y_lo + y_hi) / 2, z)
    return Support(frame, ((x_hi - x_lo) / 2, (y_hi - y_lo) / 2), max_height, board, count, wall_bias)


def _place(layout: Layout, yaw: float, shift_xy) -> Layout:
    """The family-frame layout turned by ``yaw`` about the table's z axis and shifted by ``shift_xy``."""
    T = rot_z(yaw)
    T[0, 3], T[1, 3] = shift_xy
    fixtures = [Fixture(f.kind, T @ f.pose, f.extents) for f in layout.fixtures]
    supports = [dataclasses.replace(s, frame=T @ s.frame) for s in layout.supports]
    centre = T[:3, :3] @ layout.view_centre + T[:3, 3]
    return Layout(fixtures, supports, centre, layout.view_distance_m, layout.view_elevation_rad)


def fits_table(layout: Layout, half_x: float, half_y: float, margin: float = 0.0) -> bool:
    """Every fixture's corners lie on the table top (``margin`` inside its edges)."""
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    for f in layout.fixtures:
        corners = (signs * f.extents / 2) @ f.pose[:3, :3].T + f.pose[:3, 3]
        if (np.abs(corners[:, 0]) > half_x - margin).any() or (np.abs(corners[:, 1]) > half_y - margin).any():
            return False
    return True


# ---------------------------------------------------------------------------------------------------------
# families (family frame: x away from the robot, the opening at the small-x face, z up from the table top)

BOARD_M = 0.02


def shelf(rng: np.random.Generator, objects_per_scene: int) -> Layout:
    """A bookcase: ``L`` in {2, 3, 4} levels (30-36 cm apart, 26-28 cm with four), 26-32 cm deep, back and
    side walls, a top board; front lips 5-9 cm high on 80% of shelves."""
    levels = int(rng.integers(2, 5))
    spacing = rng.uniform(0.3, 0.36) if levels < 4 else rng.uniform(0.26, 0.28)
    depth = rng.uniform(0.26, 0.32)
    half_w = rng.uniform(0.28, 0.38)
    x0 = rng.uniform(-0.12, 0.32 - depth - BOARD_M)
    lip = rng.uniform(0.05, 0.09) if rng.random() < 0.8 else 0.0
    t = BOARD_M
    x1 = x0 + depth
    fixtures = [
        _box("shelf_back", (x1, -half_w - t, 0.0), (x1 + t, half_w + t, levels * spacing + t)),
        _box("shelf_side", (x0, -half_w - t, 0.0), (x1, -half_w, levels * spacing + t)),
        _box("shelf_side", (x0, half_w, 0.0), (x1, half_w + t, levels * spacing + t)),
    ]
    supports = []
    per_level = _spread(objects_per_scene, levels, rng)
    for k in range(levels + 1):
        board = len(fixtures)
        fixtures.append(_box("shelf_board", (x0, -half_w, k * spacing), (x1, half_w, k * spacing + t)))
        if k == levels:
            break
        front = x0
        if lip > 0:
            fixtures.append(
                _box("shelf_lip", (x0, -half_w, k * spacing + t), (x0 + 0.015, half_w, k * spacing + t + lip))
            )
            front = x0 + 0.015
        supports.append(  # objects stand behind the lip
            _support(
                front + 0.01,
                x1 - 0.01,
                -half_w + 0.01,
                half_w - 0.01,
                k * spacing + t,
                spacing - t - 0.015,
                board,
                per_level[k],
            )
        )
    height = levels * spacing + t
    return Layout(fixtures, supports, np.array([x0, 0.0, 0.45 * height]), 0.75 + 0.5 * height, (0.1, 0.55))


def cabinet(rng: np.random.Generator, objects_per_scene: int) -> Layout:
    """A grid of cubbies with dividers; doors (hinged at the cubby's left front edge, swung out toward the
    robot) on 80% of cubbies, 15-45 degrees open. Cubbies are 26-40 cm wide and 26-32 cm high: the hand is
    20 cm across with its fingers open, so narrower ones admit almost no grasp."""
    cols = int(rng.integers(2, 4))
    rows = int(rng.integers(1, 3))
    # a kitchen cubby: the hand is 20 cm across with its fingers open, so narrower ones admit no grasp
    width = rng.uniform(0.26, 0.28) if cols == 3 else rng.uniform(0.3, 0.4)
    height = rng.uniform(0.26, 0.32)
    depth = rng.uniform(0.3, 0.36)
    x0 = rng.uniform(-0.08, 0.32 - depth - BOARD_M)
    t = BOARD_M
    half_w = cols * width / 2
    x1 = x0 + depth
    top = rows * height + t
    fixtures = [_box("cabinet_back", (x1, -half_w - t, 0.0), (x1 + t, half_w + t, top))]
    for c in range(cols + 1):  # side walls and dividers
        y = -half_w + c * width
        y_lo, y_hi = (y - t, y) if c == 0 else (y, y + t) if c == cols else (y - t / 2, y + t / 2)
        fixtures.append(
            _box("cabinet_wall" if c in (0, cols) else "cabinet_divider", (x0, y_lo, 0.0), (x1, y_hi, top))
        )
    boards = []
    for r in range(rows + 1):
        boards.append(len(fixtures))
        fixtures.append(_box("cabinet_board", (x0, -half_w, r * height), (x1, half_w, r * height + t)))
    counts = _spread(objects_per_scene, rows * cols, rng)
    supports = []
    door_t = 0.015
    for r in range(rows):
        for c in range(cols):
            y_lo = -half_w + c * width + (t if c == 0 else t / 2)
            y_hi = -half_w + (c + 1) * width - (t if c == cols - 1 else t / 2)
            z = r * height + t
            supports.append(
                _support(
                    x0 + 0.02,
                    x1 - 0.01,
                    y_lo + 0.01,
                    y_hi - 0.01,
                    z,
                    height - t - 0.015,
                    boards[r],
                    counts[r * cols + c],
                )
            )
            if rng.random() < 0.8:
                angle = rng.uniform(np.deg2rad(15.0), np.deg2rad(45.0))
                door_w = y_hi - y_lo - 0.004
                door_h = height - t - 0.004
                # closed: the plate just in front of the opening, from the hinge (y_lo) along +y; it swings
                # out toward the robot (-x) by ``angle`` about the vertical hinge axis at (x0 - door_t, y_lo).
                hinge = np.array([x0 - door_t, y_lo + 0.002, z + 0.002])
                local = np.eye(4)
                local[:3, 3] = (door_t / 2, door_w / 2, door_h / 2)
                H = rot_z(angle)
                H[:3, 3] = hinge
                fixtures.append(Fixture("cabinet_door", H @ local, np.array([door_t, door_w, door_h])))
    return Layout(fixtures, supports, np.array([x0, 0.0, 0.45 * top]), 0.75 + 0.5 * top, (0.1, 0.55))


def bin_(rng: np.random.Generator, objects_per_scene: int) -> Layout:
    """One or two deep open-top boxes (walls 24-32 cm, floor 1.5 cm; 35-45 cm wide alone, 58-72 cm for the
    pair) side by side; objects inside, 70% of them pushed against a wall or into a corner. Cameras look down
    steeply (46-69 degrees) to see inside."""
    count = 1 if rng.random() < 0.5 else 2
    wall = 0.015
    fixtures, supports = [], []
    depth = rng.uniform(0.26, 0.36)
    x0 = rng.uniform(-0.16, 0.3 - depth)
    half_total = rng.uniform(0.175, 0.225) if count == 1 else rng.uniform(0.29, 0.36)
    counts = _spread(objects_per_scene, count, rng)
    gap = 0.02
    for b in range(count):
        w = (2 * half_total - gap * (count - 1)) / count
        y_lo = -half_total + b * (w + gap)
        y_hi = y_lo + w
        h = rng.uniform(0.24, 0.32)
        x1 = x0 + depth
        floor = len(fixtures)
        fixtures.append(_box("bin_floor", (x0, y_lo, 0.0), (x1, y_hi, wall)))
        fixtures.append(_box("bin_wall", (x0, y_lo, wall), (x0 + wall, y_hi, h)))
        fixtures.append(_box("bin_wall", (x1 - wall, y_lo, wall), (x1, y_hi, h)))
        fixtures.append(_box("bin_wall", (x0 + wall, y_lo, wall), (x1 - wall, y_lo + wall, h)))
        fixtures.append(_box("bin_wall", (x0 + wall, y_hi - wall, wall), (x1 - wall, y_hi, h)))
        supports.append(
            _support(
                x0 + wall + 0.003,
                x1 - wall - 0.003,
                y_lo + wall + 0.003,
                y_hi - wall - 0.003,
                wall,
                1.0,
                floor,
                counts[b],
                wall_bias=0.7,
            )
        )
    return Layout(fixtures, supports, np.array([x0 + depth / 2, 0.0, 0.05]), None, (0.8, 1.2))


def overhang(rng: np.random.Generator, objects_per_scene: int) -> Layout:
    """A plate (2 cm) on two legs across the table near the robot, its underside 20-30 cm above the table;
    three in four objects stand behind it, so the arm must pass under or over the plate to reach them, the
    others under it."""
    clearance = rng.uniform(0.2, 0.3)
    plate_x = rng.uniform(0.16, 0.24)
    x_lo = rng.uniform(-0.34, -0.2)
    half_w = rng.uniform(0.3, 0.4)
    t = BOARD_M
    leg = 0.04
    fixtures = [
        _box("overhang_plate", (x_lo, -half_w, clearance), (x_lo + plate_x, half_w, clearance + t)),
        _box("overhang_leg", (x_lo, -half_w, 0.0), (x_lo + plate_x, -half_w + leg, clearance)),
        _box("overhang_leg", (x_lo, half_w - leg, 0.0), (x_lo + plate_x, half_w, clearance)),
    ]
    under = objects_per_scene // 4
    inner = (-half_w + leg + 0.01, half_w - leg - 0.01)
    supports = [
        _support(x_lo + 0.01, x_lo + plate_x - 0.01, *inner, 0.0, clearance - 0.02, None, under),
        _support(x_lo + plate_x + 0.03, 0.2, *inner, 0.0, 1.0, None, objects_per_scene - under),
    ]
    return Layout(fixtures, supports, np.array([x_lo + plate_x, 0.0, 0.08]), None, (0.3, 0.8))


def dense(rng: np.random.Generator, objects_per_scene: int) -> Layout:
    """No fixture: ``objects_per_scene`` (20 or more) objects packed on the table top."""
    return Layout(
        [],
        [_support(-0.24, 0.24, -0.33, 0.33, 0.0, 1.0, None, objects_per_scene)],
        np.array([0.0, 0.0, 0.04]),
        0.85,
        None,
    )


BUILDERS = {"shelf": shelf, "cabinet": cabinet, "bin": bin_, "overhang": overhang, "dense": dense}
#: objects per scene of each family at the full preset (``objects_per_scene`` overrides it)
DEFAULT_OBJECTS = {"shelf": 10, "cabinet": 6, "bin": 8, "overhang": 8, "dense": 22}
#: yaw (rad) and sideways shift (m) of the fixture on the table
YAW_RANGE_RAD = 0.2
SHIFT_Y_RANGE_M = 0.05


#: How far back along its approach (m) a family's grasp proposer checks the hand against the fixtures: at the
#: labeller's 10 cm pre-grasp standoff and on to this, every 2.5 cm or less. A proposer for a shelf or a
#: cabinet checks that the hand comes in over the lip or past the door, not only that its pre-grasp is free;
#: without this, 62% of shelf and 79% of cabinet labels were pre-grasp IK failures on a board or door and
#: their positive rates 17% and 10% (issue 14's band is 20-40%; docs/benchmark.md gives the probes).
APPROACH_CLEAR_M = {"shelf": 0.15, "cabinet": 0.12, "bin": 0.10, "overhang": 0.10}
#: Layout revision of each family, written into the shard's generator string: a resume refuses to mix shards
#: of two revisions (2: December 2026, the approach corridor, deeper bins, objects behind the overhang).
LAYOUT_REVISION = {"shelf": 2, "cabinet": 2, "bin": 2, "overhang": 2, "dense": 1}


def approach_standoffs(env: str, pregrasp_standoff_m: float) -> np.ndarray:
    """Standoffs (m) at which the hand of a grasp of ``env`` must clear the fixtures: the pre-grasp standoff
    alone for a family without an entry in ``APPROACH_CLEAR_M``."""
    far = max(APPROACH_CLEAR_M.get(env, pregrasp_standoff_m), pregrasp_standoff_m)
    steps = int(np.ceil((far - pregrasp_standoff_m) / 0.025 - 1e-9)) + 1
    return np.linspace(pregrasp_standoff_m, far, steps)


def _spread(total: int, bins: int, rng: np.random.Generator) -> list[int]:
    """``total`` objects over ``bins`` supports, each getting at least one when ``total >= bins``."""
    counts = [total // bins] * bins
    for k in rng.permutation(bins)[: total % bins]:
        counts[int(k)] += 1
    return counts


def build_layout(
    env: str,
    rng: np.random.Generator,
    objects_per_scene: int,
    half_x: float,
    half_y: float,
    attempts: int = 50,
) -> Layout:
    """A family's fixtures and supports in the table frame, re-drawn (same stream) until it fits the table.

    Raises:
        ValueError: an unknown or fixture-less family, or no draw in ``attempts`` that fits the table.
    """
    check_family(env)
    if env == "tabletop":
        raise ValueError("the tabletop family has no layout of fixtures; use mofeas.data.scenes.build_scene")
    for _ in range(attempts):
        local = BUILDERS[env](rng, objects_per_scene)
        yaw = rng.uniform(-YAW_RANGE_RAD, YAW_RANGE_RAD) if env != "dense" else 0.0
        shift = (0.0, rng.uniform(-SHIFT_Y_RANGE_M, SHIFT_Y_RANGE_M) if env != "dense" else 0.0)
        layout = _place(local, yaw, shift)
        if fits_table(layout, half_x, half_y, margin=0.005):
            return layout
    raise ValueError(
        f"{env}: no layout in {attempts} draws fits the {2 * half_x:.2f} x {2 * half_y:.2f} m table top"
    )
