# SPDX-License-Identifier: Apache-2.0
"""``mofeas audit``: what decided each label, and whether the labels measure motion feasibility.

:func:`audit` reads label files (schema v2, ``docs/shard-format.md``) with their shards and reports per split
(the shard's ``split`` attribute), as ``docs/audit.md`` describes:

1. the deciding causes: failure stage x obstacle class (:class:`mofeas.io.Cause`), and the robot links;
2. spurious target blocks (shards with ground truth only): labels blamed on the target although the robot's
   collision meshes at ``cause_q`` stay more than 2 mm clear of the target's true mesh, measured with
   python-fcl on the URDF's meshes (independent of the C++ checker and its voxels);
3. budget noise: the path-stage failures re-planned with 10x and 100x the iteration budget through
   :func:`mofeas.label` with the file's settings and per-grasp seeds, and the fraction that turns feasible;
4. the positive rate and failure-mode mix beside the paper's (24.1% positive, four failure modes);
5. the rule (``target_exclusion``) and its parameter, read from the files.

Bad input raises :class:`AuditError` (a ``ValueError``) before anything is computed: a v1 label file, a
missing shard, a shard whose SHA-256 differs from the label file's, label files made with different rules
or settings, two label files of one shard.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import hashlib
import io as _stdio
import json
import math
import os
import pathlib
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from mofeas import io
from mofeas.errors import MofeasError
from mofeas.io.labels import CAUSE_CLASSES, FAILURE_STAGES, Cause

#: The paper's positive rate over all labelled grasps.
PAPER_POSITIVE_RATE = 0.241
#: The paper's four failure modes (``failure_stage`` names 1-4).
PAPER_FAILURE_MODES = ("ik", "pregrasp_ik", "path", "approach_collision")
#: A target-blamed label is spurious if every robot mesh stays farther than this from the true target mesh.
SPURIOUS_CLEARANCE_M = 0.002
#: Issue 12's bound on spurious target blocks, as a fraction of all labels of a split.
SPURIOUS_BOUND = 0.01
DEFAULT_BUDGET_FACTORS = (10, 100)
#: Settings keys that change speed only (identical labels): skipped if this build does not bind them.
SPEED_ONLY_SETTINGS = frozenset({"scene_distance_field_margin_m"})
PATH_STAGE = FAILURE_STAGES.index("path")
TOP_LINKS = 8
#: Spurious (and real) target blocks listed by name in the report, per split.
MAX_EXAMPLES = 10


class AuditError(MofeasError, ValueError):
    """Input the audit refuses (names the file and what is wrong); nothing is written then."""


# --------------------------------------------------------------------------------------------------------
# settings


def _flatten(d: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in d.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _convert(current, value, where: str):
    """``value`` (from JSON) as the type of the binding's ``current`` attribute value."""
    members = getattr(type(current), "__members__", None)
    if members is not None:  # a pybind11 enum: by name, case-insensitive
        if isinstance(value, str):
            by_name = {name.lower(): member for name, member in members.items()}
            if value.lower() in by_name:
                return by_name[value.lower()]
        raise AuditError(f"settings: {where} = {value!r} is not one of {sorted(members)}")
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise AuditError(f"settings: {where} = {value!r}, expected true/false")
        return value
    if isinstance(current, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise AuditError(f"settings: {where} = {value!r}, expected an integer")
        return value
    if isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise AuditError(f"settings: {where} = {value!r}, expected a number")
        return float(value)
    if isinstance(current, str):
        if not isinstance(value, str):
            raise AuditError(f"settings: {where} = {value!r}, expected a string")
        return value
    raise AuditError(f"settings: {where}: cannot set a {type(current).__name__} from JSON")


def _apply(obj, data: dict, prefix: str, skipped: list[str]) -> None:
    for key, value in data.items():
        where = f"{prefix}{key}"
        if not hasattr(obj, key):
            if where in SPEED_ONLY_SETTINGS:
                skipped.append(where)
                continue
            raise AuditError(f"settings: {where!r} is not a LabelSettings field of this build")
        if isinstance(value, dict):
            _apply(getattr(obj, key), value, f"{where}.", skipped)
            continue
        try:
            setattr(obj, key, _convert(getattr(obj, key), value, where))
        except (TypeError, ValueError) as e:
            if isinstance(e, AuditError):
                raise
            raise AuditError(f"settings: {where} = {value!r}: {e}") from e


def _json_value(value):
    members = getattr(type(value), "__members__", None)
    return value.name.lower() if members is not None else value


def settings_from_json(settings: str | dict):
    """The ``_core.LabelSettings`` a label file's ``settings`` JSON describes (every field, nested
    ``planner`` and ``ik`` too).

    Starts from :func:`mofeas.labelling.default_settings` and sets every key of the JSON; then checks
    that the object's own ``to_json()`` gives back every value of the file (keys the build does not know
    are refused, except speed-only ones such as ``scene_distance_field_margin_m`` when not bound).

    Raises:
        AuditError: not JSON, an unknown key, a value of the wrong type, or settings that do not round-trip.
    """
    from mofeas.labelling import default_settings

    if isinstance(settings, str):
        try:
            data = json.loads(settings)
        except json.JSONDecodeError as e:
            raise AuditError(f"settings: not JSON ({e})") from e
    else:
        data = settings
    if not isinstance(data, dict):
        raise AuditError(f"settings: expected a JSON object, got {data!r}")
    obj = default_settings()
    skipped: list[str] = []
    _apply(obj, data, "", skipped)
    if hasattr(obj, "to_json"):
        back = _flatten(json.loads(obj.to_json()))
        for key, want in _flatten(data).items():
            if key in skipped or key not in back:
                continue
            got = back[key]
            same = got == want or (
                isinstance(got, float)
                and isinstance(want, (int, float))
                and math.isclose(got, want, rel_tol=1e-12)
            )
            if not same and str(_json_value(got)).lower() != str(want).lower():
                raise AuditError(
                    f"settings: {key} = {want!r} in the file, but the labeller's settings give {got!r}"
                )
    return obj


def describe_rule(settings: dict) -> dict:
    """The target-exclusion rule and its parameter, from a label file's settings."""
    rule = settings.get("target_exclusion")
    out = {"target_exclusion": rule if rule is not None else "not recorded (ball before issue 12)"}
    if rule == "jaw":
        out["target_clearance_m"] = settings.get("target_clearance_m")
    else:
        out["epsilon_m"] = settings.get("epsilon_m")
    return out


# --------------------------------------------------------------------------------------------------------
# ground truth and the independent distance check


def truth_object_meshes(scene: io.ShardScene) -> dict | None:
    """The true meshes of a scene's objects, ``{object id: trimesh.Trimesh}`` in the table frame, or None if
    the shard stores no ground truth for the scene (``mofeas.data.truth.object_meshes``)."""
    if getattr(scene, "truth", None) is None:
        return None
    from mofeas.data import truth

    return truth.object_meshes(scene)


def _origin(element) -> np.ndarray:
    pose = np.eye(4)
    if element is None:
        return pose
    xyz = [float(v) for v in element.get("xyz", "0 0 0").split()]
    r, p, y = (float(v) for v in element.get("rpy", "0 0 0").split())
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    pose[:3, :3] = rz @ ry @ rx  # URDF: fixed-axis roll, pitch, yaw
    pose[:3, 3] = xyz
    return pose


@dataclasses.dataclass
class _Part:
    link: str
    link_index: int  # into the FK binding's link_names
    origin: np.ndarray  # collision origin in the link frame
    geometry: object  # fcl geometry (solid: Convex or Box)
    vertices: np.ndarray  # [V, 3] in the part frame (for the containment test)
    radius: float  # bounding sphere about the part frame's origin


class RobotMeshes:
    """The Panda's URDF collision geometry as python-fcl solids: each link's STL mesh as the convex solid
    of its vertices (``fcl.Convex``; the shipped meshes are convex to about 1 mm) and the fingers' boxes as
    ``fcl.Box``. Link poses come from the mofeas FK binding (``RobotModel.link_poses``)."""

    def __init__(self, description: os.PathLike | str | None = None, robot=None) -> None:
        import fcl
        import trimesh

        from mofeas.robot import asset_dir, load_panda

        description = pathlib.Path(description) if description is not None else asset_dir()
        self.robot = load_panda() if robot is None else robot
        names = list(self.robot.link_names)
        root = ET.parse(description / "urdf" / "panda.urdf").getroot()
        self.parts: list[_Part] = []
        for link in root.findall("link"):
            name = link.get("name")
            for collision in link.findall("collision"):
                if name not in names:
                    raise AuditError(f"{description}: link {name} of the URDF is not in the robot model")
                geometry = collision.find("geometry")
                mesh, box = geometry.find("mesh"), geometry.find("box")
                if mesh is not None:
                    relative = mesh.get("filename").split("package://panda_description/")[-1]
                    hull = trimesh.load(description / relative, force="mesh").convex_hull
                    vertices = np.asarray(hull.vertices, dtype=np.float64)
                    faces = np.hstack([np.full((len(hull.faces), 1), 3), hull.faces]).ravel().astype(np.int32)
                    shape = fcl.Convex(vertices, len(hull.faces), faces)
                elif box is not None:
                    size = np.array([float(v) for v in box.get("size").split()])
                    shape = fcl.Box(*size)
                    vertices = (
                        np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
                        * size
                        / 2
                    )
                else:
                    continue
                self.parts.append(
                    _Part(
                        name,
                        names.index(name),
                        _origin(collision.find("origin")),
                        shape,
                        vertices,
                        float(np.linalg.norm(vertices, axis=1).max()),
                    )
                )
        self.max_opening = float(self.robot.max_opening)

    def part_poses(self, q: np.ndarray, opening_m: float, base_pose: np.ndarray) -> list[np.ndarray]:
        """Each part's pose in the table frame at ``q`` with the jaw opened to ``opening_m`` (clamped)."""
        opening = float(np.clip(opening_m, 0.0, self.max_opening))
        # cause_q is stored as float32: a joint at its limit can round just past it.
        q = np.clip(np.asarray(q, dtype=np.float64), self.robot.lower_limits, self.robot.upper_limits)
        links = np.asarray(self.robot.link_poses(q, opening))
        return [base_pose @ links[p.link_index] @ p.origin for p in self.parts]

    def clearance(
        self, q, opening_m: float, base_pose: np.ndarray, target: TargetMesh, stop_below: float | None = None
    ) -> tuple[float, str]:
        """Smallest distance (m, 0 when touching, intersecting or inside) from the robot's meshes to the
        target's mesh, and the link it is measured from. ``stop_below``: return as soon as a part is at
        most that close."""
        import fcl

        best, best_link = math.inf, ""
        for part, pose in zip(self.parts, self.part_poses(q, opening_m, base_pose)):
            centre = pose[:3, 3]
            gap = np.linalg.norm(np.maximum(0.0, np.maximum(target.lower - centre, centre - target.upper)))
            if gap - part.radius > best:  # its bounding sphere cannot beat the best so far
                continue
            obj = fcl.CollisionObject(part.geometry, fcl.Transform(pose[:3, :3], pose[:3, 3]))
            d = fcl.distance(obj, target.object, fcl.DistanceRequest(), fcl.DistanceResult())
            d = max(0.0, float(d))  # fcl reports a negative value when the shapes intersect
            if d > 0.0 and target.contains(part.vertices[:1] @ pose[:3, :3].T + pose[:3, 3]):
                d = 0.0  # a part wholly inside the target: the target's surface alone does not show it
            if d < best:
                best, best_link = d, part.link
            if stop_below is not None and best <= stop_below:
                break
        return best, best_link


class TargetMesh:
    """A true object mesh as a python-fcl BVH (surface triangles) plus a containment test for robot parts
    that lie wholly inside it (a watertight mesh; otherwise surfaces only)."""

    def __init__(self, mesh) -> None:
        import fcl

        self.mesh = mesh
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        model = fcl.BVHModel()
        model.beginModel(len(vertices), len(faces))
        model.addSubModel(vertices, faces)
        model.endModel()
        self.object = fcl.CollisionObject(model, fcl.Transform())
        self.lower, self.upper = vertices.min(axis=0), vertices.max(axis=0)
        self.watertight = bool(mesh.is_watertight)

    def contains(self, points: np.ndarray) -> bool:
        """Whether any point lies inside the (watertight) mesh: generalised winding number, in numpy."""
        if not self.watertight:
            return False
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        points = points[((points >= self.lower) & (points <= self.upper)).all(axis=1)]
        if not len(points):
            return False
        tri = np.asarray(self.mesh.triangles, dtype=np.float64)  # [F, 3, 3]
        for p in points:
            a, b, c = (tri[:, k] - p for k in range(3))
            la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
            numerator = np.einsum("ij,ij->i", a, np.cross(b, c))
            denominator = (
                la * lb * lc
                + np.einsum("ij,ij->i", a, b) * lc
                + np.einsum("ij,ij->i", a, c) * lb
                + np.einsum("ij,ij->i", b, c) * la
            )
            winding = np.arctan2(numerator, denominator).sum() / (2 * np.pi)  # sum of solid angles / 4 pi
            if abs(winding) > 0.5:
                return True
        return False


@functools.lru_cache(maxsize=1)
def _robot_meshes() -> RobotMeshes:
    return RobotMeshes()


# --------------------------------------------------------------------------------------------------------
# inputs


@dataclasses.dataclass
class _Input:
    labels: io.LabelFile
    shard_path: pathlib.Path
    split: str
    source: str


def _sha256(path: pathlib.Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _find_shard(shards_dir: pathlib.Path, labels: io.LabelFile) -> pathlib.Path:
    name = labels.shard
    candidates = [shards_dir / name] if (shards_dir / name).is_file() else []
    candidates += sorted(p for p in shards_dir.rglob(name) if p.is_file() and p not in candidates)
    if not candidates:
        raise AuditError(
            f"{labels.path}: its shard {name!r} is missing from {shards_dir} (searched recursively)"
        )
    for candidate in candidates:
        if _sha256(candidate) == labels.shard_sha256:
            return candidate
    raise AuditError(
        f"{labels.path}: made from another shard: its shard_sha256 {labels.shard_sha256[:12]}... matches none of "
        f"{', '.join(str(c) for c in candidates)} (relabel this shard, or point --shards at the one it was made from)"
    )


def _settings_difference(a: dict, b: dict) -> list[str]:
    fa, fb = _flatten(a), _flatten(b)
    return [
        f"{k}: {fa.get(k, '(absent)')!r} vs {fb.get(k, '(absent)')!r}"
        for k in sorted(set(fa) | set(fb))
        if fa.get(k, None) != fb.get(k, None) or (k in fa) != (k in fb)
    ]


def _load_inputs(label_files: Sequence[os.PathLike | str], shards_dir: pathlib.Path) -> list[_Input]:
    if not label_files:
        raise AuditError("no label files given")
    if not shards_dir.is_dir():
        raise AuditError(f"{shards_dir}: the shards folder does not exist")
    inputs: list[_Input] = []
    first: io.LabelFile | None = None
    seen_shards: dict[pathlib.Path, pathlib.Path] = {}
    for path in map(pathlib.Path, label_files):
        try:
            labels = io.read_labels(path, timings=False)
        except io.ShardError as e:
            raise AuditError(str(e)) from e
        if not labels.has_causes:
            raise AuditError(
                f"{path}: a schema v{labels.schema_version} label file: it names no deciding causes; "
                "relabel with this version (mofeas-label, or mofeas label)"
            )
        if first is None:
            first = labels
        else:
            diff = _settings_difference(first.settings, labels.settings)
            if labels.max_iterations != first.max_iterations:
                diff.insert(0, f"max_iterations: {first.max_iterations} vs {labels.max_iterations}")
            if diff:
                raise AuditError(
                    f"{path}: made with other rules or settings than {first.path}, so they cannot be audited "
                    f"together ({'; '.join(diff[:4])}{'; ...' if len(diff) > 4 else ''}); audit them apart"
                )
            if labels.link_names != first.link_names:
                raise AuditError(f"{path}: link_names differ from {first.path}: another robot")
        shard_path = _find_shard(shards_dir, labels)
        if shard_path.resolve() in seen_shards:
            raise AuditError(
                f"{path}: a second label file of shard {shard_path} (the first: {seen_shards[shard_path.resolve()]})"
            )
        seen_shards[shard_path.resolve()] = path
        try:
            io.labels._check_against_shard(labels, shard_path)
            header = io.read_shard_header(shard_path)
        except io.ShardError as e:
            raise AuditError(str(e)) from e
        inputs.append(_Input(labels, shard_path, header.split, header.source))
    return inputs


# --------------------------------------------------------------------------------------------------------
# the report, per split


def _fraction(n: int, d: int) -> float | None:
    return n / d if d else None


def _causes(inputs: list[_Input]) -> dict:
    table = np.zeros((len(FAILURE_STAGES), len(CAUSE_CLASSES)), dtype=np.int64)
    link_names = inputs[0].labels.link_names or []
    links = np.zeros(len(link_names), dtype=np.int64)
    links_by_class: dict[str, np.ndarray] = {}
    for inp in inputs:
        for lab in inp.labels.scenes.values():
            np.add.at(table, (lab.failure_stage.astype(np.int64), lab.cause_class.astype(np.int64)), 1)
            has_link = lab.cause_link >= 0
            np.add.at(links, lab.cause_link[has_link].astype(np.int64), 1)
            for c in np.unique(lab.cause_class[has_link]):
                name = CAUSE_CLASSES[c]
                acc = links_by_class.setdefault(name, np.zeros(len(link_names), dtype=np.int64))
                np.add.at(acc, lab.cause_link[has_link & (lab.cause_class == c)].astype(np.int64), 1)
    total = int(table.sum())
    with_link = int(links.sum())

    def top(counts: np.ndarray) -> list[dict]:
        order = [int(i) for i in np.argsort(-counts, kind="stable") if counts[i] > 0][:TOP_LINKS]
        n = int(counts.sum())
        return [{"link": link_names[i], "count": int(counts[i]), "share": counts[i] / n} for i in order]

    return {
        "labels": total,
        "by_stage": {
            FAILURE_STAGES[s]: {
                CAUSE_CLASSES[c]: int(table[s, c]) for c in range(len(CAUSE_CLASSES)) if table[s, c]
            }
            for s in range(len(FAILURE_STAGES))
            if table[s].any()
        },
        "by_class": {CAUSE_CLASSES[c]: int(table[:, c].sum()) for c in range(len(CAUSE_CLASSES))},
        "labels_with_link": with_link,
        "top_links": top(links),
        "top_links_by_class": {name: top(acc) for name, acc in sorted(links_by_class.items())},
    }


def _failure_modes(inputs: list[_Input]) -> dict:
    counts = np.zeros(len(FAILURE_STAGES), dtype=np.int64)
    for inp in inputs:
        for lab in inp.labels.scenes.values():
            counts += np.bincount(lab.failure_stage, minlength=len(FAILURE_STAGES))[: len(FAILURE_STAGES)]
    total = int(counts.sum())
    infeasible = total - int(counts[0])
    feasible = int(counts[0])
    return {
        "labels": total,
        "feasible": feasible,
        "positive_rate": _fraction(feasible, total),
        "paper_positive_rate": PAPER_POSITIVE_RATE,
        "failure_modes": {
            FAILURE_STAGES[s]: {
                "count": int(counts[s]),
                "fraction_of_labels": _fraction(int(counts[s]), total),
                "fraction_of_failures": _fraction(int(counts[s]), infeasible),
                "paper_mode": FAILURE_STAGES[s] in PAPER_FAILURE_MODES,
            }
            for s in range(1, len(FAILURE_STAGES))
        },
    }


def _target_blocks(inputs: list[_Input], progress: bool, meshes_of: Callable) -> dict:
    """Labels blamed on the target: real (a robot mesh within 2 mm of the true target mesh) or spurious."""
    total = sum(inp.labels.num_labels for inp in inputs)
    blamed = real = spurious = no_q = no_truth = mismatched = 0
    examples: dict[str, list[dict]] = {"spurious": [], "real": []}
    jobs = []
    for inp in inputs:
        for key, lab in inp.labels.scenes.items():
            rows = np.flatnonzero(lab.cause_class == Cause.TARGET)
            if len(rows):
                jobs.append((inp, key, lab, rows))
                blamed += len(rows)
    checked_scenes = 0
    if jobs:
        from tqdm import tqdm

        bar = tqdm(total=blamed, desc="target blocks (fcl)", unit="label", disable=not progress, leave=False)
        robot = None
        for inp, key, lab, rows in jobs:
            scene = io.read_scene(inp.shard_path, key)
            truth = meshes_of(scene)
            if truth is None:
                no_truth += len(rows)
                bar.update(len(rows))
                continue
            checked_scenes += 1
            robot = robot or _robot_meshes()
            targets: dict[int, TargetMesh] = {}
            for i in rows:
                bar.update(1)
                target_id = int(scene.grasp_object_ids[i])
                if int(lab.cause_object[i]) != target_id:
                    mismatched += 1
                q = lab.cause_q[i]
                if not np.isfinite(q).all():
                    no_q += 1
                    continue
                if target_id not in truth:
                    raise AuditError(
                        f"{inp.shard_path}: scene {key}: the ground truth has no object {target_id}"
                    )
                if target_id not in targets:
                    targets[target_id] = TargetMesh(truth[target_id])
                distance, link = robot.clearance(
                    q, float(scene.grasps[i, 1]), scene.robot_base_pose, targets[target_id]
                )
                kind = "real" if distance <= SPURIOUS_CLEARANCE_M else "spurious"
                real += kind == "real"
                spurious += kind == "spurious"
                if len(examples[kind]) < MAX_EXAMPLES:
                    examples[kind].append(
                        {
                            "label_file": inp.labels.path.name,
                            "scene": key,
                            "grasp": int(i),
                            "stage": FAILURE_STAGES[lab.failure_stage[i]],
                            "cause_link": (inp.labels.link_names or [])[lab.cause_link[i]]
                            if lab.cause_link[i] >= 0
                            else None,
                            "closest_link": link,
                            "distance_m": distance,
                        }
                    )
        bar.close()
    checked = real + spurious
    available = checked_scenes > 0
    if not jobs:  # nothing blamed on the target: the check holds (0 spurious) wherever the truth is stored
        available = any(
            meshes_of(io.read_scene(inp.shard_path, key)) is not None
            for inp in inputs
            for key in list(inp.labels.scenes)[:1]
        )
    return {
        "available": available,
        "clearance_m": SPURIOUS_CLEARANCE_M,
        "labels": total,
        "target_blamed": blamed,
        "checked": checked,
        "real": real,
        "spurious": spurious,
        "spurious_fraction_of_labels": _fraction(spurious, total) if available else None,
        "real_fraction_of_labels": _fraction(real, total) if available else None,
        "bound": SPURIOUS_BOUND,
        "within_bound": (spurious / total <= SPURIOUS_BOUND) if available and total else None,
        "unchecked_no_truth": no_truth,
        "unchecked_no_configuration": no_q,
        "cause_object_not_the_grasp_target": mismatched,
        "examples": examples,
    }


def _path_failures(inputs: list[_Input]) -> list[tuple[_Input, str, int]]:
    out = []
    for inp in inputs:
        for key, lab in inp.labels.scenes.items():
            out += [(inp, key, int(i)) for i in np.flatnonzero(lab.failure_stage == PATH_STAGE)]
    return out


def _check_seeds(chosen: list[tuple[_Input, str, int]]) -> None:
    from mofeas import _core

    for inp, key, i in chosen:
        want = int(inp.labels.scenes[key].seed[i])
        got = int(_core.grasp_seed(inp.labels.seed, inp.labels.shard, key, i))
        if got != want:
            raise AuditError(
                f"{inp.labels.path}: scene {key} grasp {i}: seed {want} is not grasp_seed(run seed "
                f"{inp.labels.seed}, {inp.labels.shard!r}, {key!r}, {i}) = {got}: the file was not made by this "
                "labeller, so its path failures cannot be re-planned with the same seeds"
            )


def relabel_grasp(scene: io.ShardScene, labels: io.LabelFile, key: str, i: int, settings, robot=None):
    """Labels grasp ``i`` of scene ``key`` again with ``settings`` and the label file's run seed; returns
    ``mofeas.labelling.label``'s ``SceneLabels`` (index ``i`` is the grasp). The grasp keeps its row index (the rows before
    it are NaN, refused at once as invalid input), so the labeller derives the file's per-grasp seed from
    (run seed, shard name, scene key, grasp index).

    Raises:
        AuditError: the re-label drew another seed than the file records for the grasp.
    """
    from mofeas.labelling import label

    rows = np.full((i + 1, io.GRASP_ARRAY_LEN), np.nan)
    rows[i] = scene.grasps[i]
    out = label(
        scene.points,
        scene.object_ids,
        rows,
        scene.robot_base_pose,
        table_plane=scene.table_plane,
        seed=labels.seed,
        shard_name=labels.shard,
        scene_key=key,
        settings=settings,
        threads=1,
        robot=robot,
    )
    seed = int(out.seed[i])
    if seed != int(labels.scenes[key].seed[i]):
        raise AuditError(
            f"{labels.path}: scene {key} grasp {i}: the re-plan drew seed {seed}, the file has "
            f"{int(labels.scenes[key].seed[i])}"
        )
    return out


def planner_trees(shard_path, key: str, scene, labels_file, grasp_index: int):
    """RRT-Connect's trees for grasp ``grasp_index`` of a scene: the grasp is labelled again with the label
    file's settings and per-grasp seed, the planner keeping its trees. Returns ``(tcp [V, 3] table frame,
    parent [V], tag [V])``, 1 the start tree (home) and 2 the goal tree (the pre-grasp).

    Raises:
        ValueError: the re-label does not reproduce the stored label (stage or iterations), so the trees
            would not be the ones that decided it.
    """
    settings = settings_from_json(labels_file.settings_json)
    settings.planner.keep_trees = True
    out = relabel_grasp(scene, labels_file, key, grasp_index, settings)
    stored = labels_file.scenes[key]
    got = (int(out.failure_stage[grasp_index]), int(out.iterations[grasp_index]))
    want = (int(stored.failure_stage[grasp_index]), int(stored.iterations[grasp_index]))
    if got != want:
        raise ValueError(
            f"{shard_path} scene {key} grasp {grasp_index}: re-planning gave (stage, iterations) {got}, the label "
            f"file has {want}; relabel with this build to draw its trees"
        )
    tcp, parent, tag = out.trees[grasp_index]
    base = np.asarray(scene.robot_base_pose, dtype=np.float64)
    return tcp @ base[:3, :3].T + base[:3, 3], np.asarray(parent), np.asarray(tag)


def _replan_one(job, settings, robot) -> dict:
    """Re-plans one path failure (``relabel_grasp``) and summarises the outcome."""
    inp, key, i = job
    out = relabel_grasp(io.read_scene(inp.shard_path, key), inp.labels, key, i, settings, robot)
    return {
        "feasible": bool(out.feasible[i]),
        "stage": FAILURE_STAGES[int(out.failure_stage[i])],
        "iterations": int(out.iterations[i]),
        "seed": int(out.seed[i]),
    }


def _select(failures: list, cap: int | None) -> list:
    if cap is None or len(failures) <= cap:
        return failures
    if cap == 0:
        return []
    picks = np.unique(np.round(np.linspace(0, len(failures) - 1, cap)).astype(int))  # spread over the split
    return [failures[k] for k in picks]


def _budget_noise(
    chosen: list,
    total_failures: int,
    settings_json: str,
    max_iterations: int,
    factors: Sequence[int],
    threads: int,
    progress: bool,
) -> dict:
    """Re-plans ``chosen`` path failures with each factor's budget. Budgets are nested: a grasp the planner
    solves with a budget is counted solved at the larger ones too (same seed, iterations counted exactly)."""
    from tqdm import tqdm

    from mofeas.robot import load_panda

    robot = load_panda()
    results = []
    pending = list(chosen)
    feasible_so_far = solved_so_far = not_reproduced = 0
    for factor in factors:
        settings = settings_from_json(settings_json)
        time_limit_s = float(settings.planner.time_limit_s * factor)
        settings.planner.max_iterations = int(max_iterations * factor)
        settings.planner.time_limit_s = time_limit_s
        outcomes: list[dict] = []
        if pending:
            bar = tqdm(
                total=len(pending), desc=f"re-plan x{factor}", unit="grasp", disable=not progress, leave=False
            )
            with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
                for outcome in pool.map(
                    functools.partial(_replan_one, settings=settings, robot=robot), pending
                ):
                    outcomes.append(outcome)
                    bar.update(1)
            bar.close()
        newly_feasible = sum(o["feasible"] for o in outcomes)
        # a path found: feasible, or failing at a stage after the path (the approach)
        newly_solved = sum(o["feasible"] or FAILURE_STAGES.index(o["stage"]) > PATH_STAGE for o in outcomes)
        later = [
            o["stage"]
            for o in outcomes
            if not o["feasible"] and FAILURE_STAGES.index(o["stage"]) > PATH_STAGE
        ]
        # failing before the path stage: the file's settings or seeds did not reproduce the label
        earlier = [
            o["stage"]
            for o in outcomes
            if not o["feasible"] and FAILURE_STAGES.index(o["stage"]) < PATH_STAGE
        ]
        feasible_so_far += newly_feasible
        solved_so_far += newly_solved
        not_reproduced += len(earlier)
        results.append(
            {
                "factor": int(factor),
                "max_iterations": int(max_iterations * factor),
                "time_limit_s": time_limit_s,
                "replanned": len(chosen),
                "run_now": len(pending),
                "flipped_to_feasible": feasible_so_far,
                "fraction_flipped": _fraction(feasible_so_far, len(chosen)),
                "path_found": solved_so_far,
                "fraction_path_found": _fraction(solved_so_far, len(chosen)),
                "path_found_then_failed": {st: later.count(st) for st in sorted(set(later))},
                "did_not_reach_the_path_stage": {st: earlier.count(st) for st in sorted(set(earlier))},
            }
        )
        pending = [job for job, o in zip(pending, outcomes) if o["stage"] == "path"]
    return {
        "path_failures": total_failures,
        "replanned": len(chosen),
        "capped": len(chosen) < total_failures,
        "base_max_iterations": int(max_iterations),
        "not_reproduced": not_reproduced,
        "factors": results,
    }


def audit(
    label_files: Iterable[os.PathLike | str],
    shards_dir: os.PathLike | str,
    *,
    budget_factors: Sequence[int] = DEFAULT_BUDGET_FACTORS,
    max_replans: int | None = None,
    threads: int = 1,
    progress: bool = False,
) -> dict:
    """Audits label files (schema v2) against their shards; returns the report (the JSON of ``audit.json``).

    Args:
        label_files: ``<stem>.labels.h5`` files, all made with one rule and one set of settings.
        shards_dir: folder holding their shards (found by the label file's ``shard`` name, searched
            recursively, checked against its ``shard_sha256``).
        budget_factors: iteration-budget multiples for re-planning path failures (increasing, > 1).
        max_replans: re-plan at most this many path failures per split (spread evenly over the split).
        threads: concurrent re-plans.
        progress: tqdm bars on stderr.

    Raises:
        AuditError: bad input (see the module docstring); raised before any long computation.
    """
    label_files = list(label_files)
    shards_dir = pathlib.Path(shards_dir)
    factors = [int(f) for f in budget_factors]
    if not factors or any(f < 2 for f in factors) or factors != sorted(set(factors)):
        raise AuditError(f"budget factors must be increasing integers above 1, got {list(budget_factors)}")
    if max_replans is not None and max_replans < 0:
        raise AuditError(f"max_replans must be >= 0, got {max_replans}")
    if threads < 1:
        raise AuditError(f"threads must be >= 1, got {threads}")
    inputs = _load_inputs(label_files, shards_dir)
    first = inputs[0].labels
    settings_from_json(first.settings_json)  # refuses settings this build cannot reproduce, before any work
    splits: dict[str, list[_Input]] = {}
    for inp in inputs:
        splits.setdefault(inp.split, []).append(inp)
    chosen_by_split = {}
    for split, group in splits.items():
        failures = _path_failures(group)
        chosen = _select(failures, max_replans)
        _check_seeds(chosen)
        chosen_by_split[split] = (failures, chosen)

    report: dict = {
        "format": "mofeas-audit",
        "version": 1,
        "rule": describe_rule(first.settings),
        "max_iterations": first.max_iterations,
        "settings": first.settings,
        "label_schema_version": first.schema_version,
        "label_files": [str(inp.labels.path) for inp in inputs],
        "shards": [str(inp.shard_path) for inp in inputs],
        "paper": {"positive_rate": PAPER_POSITIVE_RATE, "failure_modes": list(PAPER_FAILURE_MODES)},
        "spurious_clearance_m": SPURIOUS_CLEARANCE_M,
        "budget_factors": factors,
        "max_replans": max_replans,
        "splits": {},
    }
    for split in sorted(splits):
        group = splits[split]
        failures, chosen = chosen_by_split[split]
        entry = {
            "label_files": len(group),
            "sources": sorted({inp.source for inp in group}),
            "scenes": sum(len(inp.labels.scenes) for inp in group),
            **_failure_modes(group),
            "causes": _causes(group),
            "target_blocks": _target_blocks(group, progress, truth_object_meshes),
            "budget_noise": _budget_noise(
                chosen, len(failures), first.settings_json, first.max_iterations, factors, threads, progress
            ),
        }
        report["splits"][split] = entry
    return report


# --------------------------------------------------------------------------------------------------------
# rendering


def _pct(x: float | None, digits: int = 1) -> str:
    return "-" if x is None else f"{100 * x:.{digits}f}%"


def render_markdown(report: dict) -> str:
    """``audit.md``: the report as Markdown tables."""
    rule = report["rule"]
    out = _stdio.StringIO()
    w = functools.partial(print, file=out)
    params = ", ".join(f"`{k}` = {v}" for k, v in rule.items())
    w("# mofeas label audit\n")
    w(
        f"Rule: {params}; RRT-Connect budget {report['max_iterations']} iterations; "
        f"{len(report['label_files'])} label file(s) (schema v{report['label_schema_version']}).\n"
    )
    for split, s in report["splits"].items():
        w(
            f"## Split `{split}` ({s['labels']} labels, {s['scenes']} clouds, {s['label_files']} shard(s), "
            f"source {', '.join(s['sources'])})\n"
        )
        w("### Positive rate and failure modes\n")
        w("| | this labelling | paper |\n|---|---|---|")
        w(
            f"| positive rate | {_pct(s['positive_rate'])} ({s['feasible']}) | {_pct(s['paper_positive_rate'])} |"
        )
        for stage, m in s["failure_modes"].items():
            paper = "failure mode" if m["paper_mode"] else "(not a paper mode)"
            w(
                f"| {stage} | {_pct(m['fraction_of_labels'])} ({m['count']}; {_pct(m['fraction_of_failures'])} of "
                f"failures) | {paper} |"
            )
        w("")
        c = s["causes"]
        classes = [name for name in CAUSE_CLASSES if c["by_class"].get(name)]
        w("### Deciding causes (labels; stage x obstacle class)\n")
        w("| stage | " + " | ".join(classes) + " | total |")
        w("|---|" + "---|" * (len(classes) + 1))
        for stage, row in c["by_stage"].items():
            w(
                f"| {stage} | "
                + " | ".join(str(row.get(name, 0)) for name in classes)
                + f" | {sum(row.values())} |"
            )
        w("| total | " + " | ".join(str(c["by_class"][name]) for name in classes) + f" | {c['labels']} |\n")
        if c["top_links"]:
            w(
                f"Robot links in the deciding contact ({c['labels_with_link']} labels): "
                + ", ".join(f"{t['link']} {t['count']} ({_pct(t['share'])})" for t in c["top_links"])
                + "\n"
            )
        t = s["target_blocks"]
        w("### Target blocks (python-fcl, true meshes, clearance 2 mm)\n")
        if not t["available"]:
            w(
                f"Not checked: no ground truth in these shards ({t['target_blamed']} labels blamed on the target).\n"
            )
        else:
            verdict = "within" if t["within_bound"] else "ABOVE"
            w("| | labels | of all labels |\n|---|---|---|")
            w(
                f"| blamed on the target | {t['target_blamed']} | {_pct(_fraction(t['target_blamed'], t['labels']), 2)} |"
            )
            w(f"| real (a robot mesh within 2 mm) | {t['real']} | {_pct(t['real_fraction_of_labels'], 2)} |")
            w(
                f"| **spurious** (all meshes > 2 mm clear) | **{t['spurious']}** | "
                f"**{_pct(t['spurious_fraction_of_labels'], 2)}** ({verdict} the {_pct(t['bound'], 0)} bound) |"
            )
            unchecked = t["unchecked_no_truth"] + t["unchecked_no_configuration"]
            if unchecked:
                w(
                    f"| not checked (no truth / no cause_q) | {t['unchecked_no_truth']} / "
                    f"{t['unchecked_no_configuration']} | |"
                )
            w("")
            if t["cause_object_not_the_grasp_target"]:
                w(
                    f"{t['cause_object_not_the_grasp_target']} target-blamed labels name another cause_object than "
                    "the grasp's object.\n"
                )
        b = s["budget_noise"]
        w("### Budget noise (path failures re-planned)\n")
        if b["path_failures"] == 0:
            w("No path-stage failures: 0 of 0 re-planned.\n")
        else:
            cap = f", capped at {b['replanned']} by --max-replans" if b["capped"] else ""
            w(f"{b['replanned']} of {b['path_failures']} path failures re-planned{cap}.\n")
            w("| budget | iterations | flipped to feasible | path found |\n|---|---|---|---|")
            for f in b["factors"]:
                w(
                    f"| {f['factor']}x | {f['max_iterations']} | {f['flipped_to_feasible']} of {f['replanned']} "
                    f"({_pct(f['fraction_flipped'])}) | {f['path_found']} ({_pct(f['fraction_path_found'])}) |"
                )
            w(
                "\nA path found but the label still infeasible failed at the approach; budgets are nested (a grasp "
                "solved with a budget counts as solved with the larger ones)."
            )
            if b["not_reproduced"]:
                w(
                    f"\n{b['not_reproduced']} re-plans failed before the path stage: those labels did not reproduce "
                    "with the file's settings and seeds."
                )
            w("")
    return out.getvalue()


def render_png(report: dict, path: os.PathLike | str) -> pathlib.Path:
    """``causes.png``: per split, a stacked bar per failure stage (share of the split's labels by cause)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    splits = list(report["splits"])
    stages = list(FAILURE_STAGES[1:])
    classes = [c.label for c in Cause if c != Cause.NONE]
    fig = Figure(figsize=(max(5.0, 4.2 * len(splits)), 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, max(1, len(splits)), squeeze=False)[0]
    colours = {name: f"C{i}" for i, name in enumerate(classes)}
    for ax, split in zip(axes, splits):
        s = report["splits"][split]
        total = max(1, s["labels"])
        bottom = np.zeros(len(stages))
        for name in classes:
            heights = np.array(
                [100 * s["causes"]["by_stage"].get(st, {}).get(name, 0) / total for st in stages]
            )
            if heights.any():
                ax.bar(range(len(stages)), heights, bottom=bottom, label=name, color=colours[name])
                bottom += heights
        ax.set_xticks(range(len(stages)), [st.replace("_", "\n") for st in stages], fontsize=8)
        ax.set_ylabel("% of labels")
        ax.set_title(f"{split}: {_pct(s['positive_rate'])} feasible", fontsize=10)
        ax.legend(fontsize=7)
    rule = report["rule"]
    fig.suptitle("deciding causes, " + ", ".join(f"{k} {v}" for k, v in rule.items()), fontsize=10)
    path = pathlib.Path(path)
    fig.savefig(path, dpi=110)
    return path


def write_report(report: dict, out_dir: os.PathLike | str) -> dict[str, pathlib.Path]:
    """Writes ``audit.json``, ``audit.md`` and ``causes.png`` into ``out_dir`` (created)."""
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "audit.json", "markdown": out_dir / "audit.md", "png": out_dir / "causes.png"}
    paths["json"].write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    paths["markdown"].write_text(render_markdown(report))
    render_png(report, paths["png"])
    return paths
