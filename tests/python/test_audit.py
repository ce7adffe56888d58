# SPDX-License-Identifier: Apache-2.0
"""``mofeas audit`` on hand-made shards and schema-v2 label files: the independent python-fcl distance with
known answers (1 mm / 3 mm gaps, a part wholly inside the target), spurious vs real target blocks, the causes
table, the JSON keys and written files, budget noise (scripted, and one real re-plan that must reproduce the
labeller's own label with the file's seed), and bad input (exit 3, nothing written)."""

from __future__ import annotations

import json

import mofeas
import numpy as np
import pytest
import trimesh
from labelling_scenes import box_shell, plate, top_grasp
from mofeas import _core, audit, io
from mofeas.cli import main
from mofeas.io import Cause

TARGET = 5
DISTRACTOR = 7
WIDTH = 0.05


def _base_pose() -> np.ndarray:
    c, s = np.cos(0.3), np.sin(0.3)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    pose[:3, 3] = [-0.5, 0.1, 0.0]
    return pose


def _link_pose(q, link: str, opening: float = WIDTH) -> np.ndarray:
    robot = mofeas.load_panda()
    return _base_pose() @ robot.link_poses(q, opening)[list(robot.link_names).index(link)]


#: The left finger's rubber tip in the URDF (panda_leftfinger frame): centre and size.
TIP_CENTRE = np.array([0.0, 7.58e-3, 45.25e-3])
TIP_SIZE = np.array([17.5e-3, 15.2e-3, 18.5e-3])


def _box_at(pose: np.ndarray, centre_local, extents) -> trimesh.Trimesh:
    local = np.eye(4)
    local[:3, 3] = centre_local
    return trimesh.creation.box(extents=extents, transform=pose @ local)


def _truth_box() -> trimesh.Trimesh:
    """The target's true mesh: a 6 cm box around the left fingertip at HOME (so HOME is a real block)."""
    return _box_at(_link_pose(mofeas.HOME, "panda_leftfinger"), TIP_CENTRE, [0.06, 0.06, 0.06])


#: A configuration that swings the arm away from the box (base joint turned by 1.5 rad).
FAR_Q = mofeas.HOME + np.array([1.5, 0, 0, 0, 0, 0, 0])


def _scene(n_grasps: int = 6) -> io.ShardScene:
    box = _truth_box()
    target = box_shell(box.bounds[0], box.bounds[1], 0.01)
    distractor = box_shell(box.bounds[0] + [0.2, 0, 0], box.bounds[1] + [0.2, 0, 0], 0.01)
    table = plate((0.2, 0.8), (-0.3, 0.3), 0.0, 0.05)
    points = np.concatenate([target, distractor, table])
    ids = np.concatenate(
        [np.full(len(target), TARGET), np.full(len(distractor), DISTRACTOR), np.full(len(table), -1)]
    )
    centre = box.bounds.mean(axis=0)
    grasps = np.stack(
        [top_grasp(centre + [0.0, 0.005 * k, 0.03], width=WIDTH, object_id=TARGET) for k in range(n_grasps)]
    )
    return io.ShardScene(
        1000, "realsense", 0, points, ids, (ids >= 0).astype(np.uint8), _base_pose(), [0, 0, 1, 0], grasps
    )


def _settings(**changes) -> str:
    data = json.loads(_core.LabelSettings().to_json())
    for key, value in changes.items():
        node = data
        *parents, leaf = key.split(".")
        for p in parents:
            node = node[p]
        node[leaf] = value
    return json.dumps(data, sort_keys=True)


LINKS = list(mofeas.load_panda().link_names)
NAN_Q = [np.nan] * 7
#: (feasible, failure_stage, cause, link, object, step, q) per grasp of the fixture scene.
ROWS = [
    (1, 0, Cause.NONE, -1, -1, -1, NAN_Q),
    (
        0,
        4,
        Cause.TARGET,
        LINKS.index("panda_leftfinger"),
        TARGET,
        20,
        mofeas.HOME,
    ),  # real: tip inside the box
    (0, 4, Cause.TARGET, LINKS.index("panda_rightfinger"), TARGET, 12, FAR_Q),  # spurious: arm far away
    (0, 3, Cause.BUDGET, -1, -1, -1, NAN_Q),
    (0, 1, Cause.KINEMATICS, -1, -1, -1, NAN_Q),
    (0, 2, Cause.DISTRACTOR, LINKS.index("panda_hand"), DISTRACTOR, -1, mofeas.HOME),
]


def _scene_labels(rows, shard_name: str, key: str, run_seed: int = 0) -> io.SceneLabels:
    f, st, cls, link, obj, step, q = zip(*rows)
    seeds = [_core.grasp_seed(run_seed, shard_name, key, i) for i in range(len(rows))]
    return io.SceneLabels(
        f,
        st,
        np.zeros(len(rows)),
        seeds,
        cause_class=cls,
        cause_link=link,
        cause_object=obj,
        cause_step=step,
        cause_q=np.array(q, dtype=np.float64),
    )


def _write(tmp_path, name="shard_a.h5", split="novel", settings=None, rows=ROWS, scene=None):
    shard = io.write_shard(tmp_path / "shards" / name, [scene or _scene(len(rows))], split)
    labels = {"000000": _scene_labels(rows, shard.name, "000000")}
    lp = io.write_labels(
        io.label_file_path(shard, tmp_path / "labels"),
        shard,
        labels,
        max_iterations=10000,
        settings=settings or _settings(),
    )
    return shard, lp


@pytest.fixture()
def truth(monkeypatch):
    """Ground truth for the fixture scene: the target box (the shard API's truth is not needed here)."""
    box = _truth_box()
    monkeypatch.setattr(audit, "truth_object_meshes", lambda scene: {TARGET: box, DISTRACTOR: box})
    return box


# ----------------------------------------------------------------------------------------------------------
# the independent distance


def test_fcl_clearance_known_answers():
    robot = audit.RobotMeshes()
    tip = _link_pose(mofeas.HOME, "panda_leftfinger")
    tip_end = (
        TIP_CENTRE[2] + TIP_SIZE[2] / 2
    )  # the pads' end along the finger's z (nothing of the robot beyond)
    for gap in (0.001, 0.003):
        box = _box_at(tip, [0.0, TIP_CENTRE[1], tip_end + gap + 0.01], [0.02, 0.02, 0.02])
        distance, link = robot.clearance(mofeas.HOME, WIDTH, _base_pose(), audit.TargetMesh(box))
        assert distance == pytest.approx(gap, abs=1e-6) and link == "panda_leftfinger"
    distance, _ = robot.clearance(FAR_Q, WIDTH, _base_pose(), audit.TargetMesh(_truth_box()))
    assert distance > 0.1
    # the fingertip alone, wholly inside a 4 cm box: no surface meets, yet it is inside (distance 0)
    enclosing = audit.TargetMesh(_box_at(tip, TIP_CENTRE, [0.04, 0.04, 0.04]))
    tip_only = audit.RobotMeshes()
    tip_only.parts = [
        p for p in tip_only.parts if p.link == "panda_leftfinger" and np.allclose(p.origin[:3, 3], TIP_CENTRE)
    ]
    assert len(tip_only.parts) == 1
    assert tip_only.clearance(mofeas.HOME, WIDTH, _base_pose(), enclosing)[0] == 0.0
    assert enclosing.contains((tip @ np.r_[TIP_CENTRE, 1.0])[None, :3])
    assert not enclosing.contains(np.array([[10.0, 10.0, 10.0]]))


# ----------------------------------------------------------------------------------------------------------
# the report


def test_spurious_target_blocks_causes_and_rates(tmp_path, truth):
    shard, lp = _write(tmp_path)
    report = audit.audit([lp], tmp_path / "shards", max_replans=0)
    assert set(report) >= {"rule", "max_iterations", "settings", "label_files", "shards", "paper", "splits"}
    assert report["rule"] == {
        "target_exclusion": "jaw",
        "target_clearance_m": json.loads(_settings())["target_clearance_m"],
    }
    s = report["splits"]["novel"]
    assert set(s) >= {"labels", "positive_rate", "failure_modes", "causes", "target_blocks", "budget_noise"}
    t = s["target_blocks"]
    assert t["available"] and t["target_blamed"] == 2 and t["checked"] == 2
    assert (t["real"], t["spurious"]) == (1, 1)
    assert t["spurious_fraction_of_labels"] == pytest.approx(1 / 6)
    assert t["within_bound"] is False
    assert t["examples"]["spurious"][0]["grasp"] == 2 and t["examples"]["real"][0]["grasp"] == 1
    assert t["examples"]["spurious"][0]["distance_m"] > audit.SPURIOUS_CLEARANCE_M
    c = s["causes"]
    assert c["by_stage"] == {
        "none": {"none": 1},
        "ik": {"kinematics": 1},
        "pregrasp_ik": {"distractor": 1},
        "path": {"budget": 1},
        "approach_collision": {"target": 2},
    }
    assert c["by_class"]["target"] == 2 and sum(c["by_class"].values()) == 6
    assert {t["link"]: t["count"] for t in c["top_links"]} == {
        "panda_leftfinger": 1,
        "panda_rightfinger": 1,
        "panda_hand": 1,
    }
    assert s["positive_rate"] == pytest.approx(1 / 6) and s["paper_positive_rate"] == 0.241
    assert s["failure_modes"]["approach_collision"]["count"] == 2
    assert s["failure_modes"]["path"]["fraction_of_failures"] == pytest.approx(1 / 5)
    b = s["budget_noise"]
    assert (b["path_failures"], b["replanned"], b["capped"]) == (1, 0, True)
    md = audit.render_markdown(report)
    assert "**1**" in md and "16.67%" in md and "capped" in md and "jaw" in md


@pytest.mark.parametrize("gap, kind", [(0.001, "real"), (0.003, "spurious")])
def test_a_target_2_mm_away_is_the_boundary(tmp_path, monkeypatch, gap, kind):
    """The target's true mesh just in front of the finger pads at cause_q: 1 mm is a real block, 3 mm not."""
    tip = _link_pose(mofeas.HOME, "panda_leftfinger")
    box = _box_at(tip, [0.0, TIP_CENTRE[1], TIP_CENTRE[2] + TIP_SIZE[2] / 2 + gap + 0.01], [0.02, 0.02, 0.02])
    monkeypatch.setattr(audit, "truth_object_meshes", lambda scene: {TARGET: box})
    _, lp = _write(tmp_path, rows=ROWS[1:2])
    t = audit.audit([lp], tmp_path / "shards", max_replans=0)["splits"]["novel"]["target_blocks"]
    assert t[kind] == 1 and t["real"] + t["spurious"] == 1
    assert t["examples"][kind][0]["distance_m"] == pytest.approx(gap, abs=1e-6)


def test_without_truth_target_blocks_are_not_checked(tmp_path, monkeypatch):
    monkeypatch.setattr(audit, "truth_object_meshes", lambda scene: None)
    _, lp = _write(tmp_path)
    t = audit.audit([lp], tmp_path / "shards", max_replans=0)["splits"]["novel"]["target_blocks"]
    assert not t["available"] and t["spurious_fraction_of_labels"] is None and t["unchecked_no_truth"] == 2
    assert "Not checked" in audit.render_markdown(audit.audit([lp], tmp_path / "shards", max_replans=0))


@pytest.mark.parametrize("with_truth", [True, False])
def test_no_label_blamed_on_the_target_is_zero_spurious_where_the_truth_is_stored(
    tmp_path, monkeypatch, with_truth
):
    # (was: "Not checked" on any split without target blames, shards with truth included)
    box = _truth_box()
    monkeypatch.setattr(audit, "truth_object_meshes", lambda scene: {TARGET: box} if with_truth else None)
    rows = [r for r in ROWS if r[2] != Cause.TARGET]
    _, lp = _write(tmp_path, rows=rows)
    report = audit.audit([lp], tmp_path / "shards", max_replans=0)
    t = report["splits"]["novel"]["target_blocks"]
    assert t["target_blamed"] == 0 and t["available"] is with_truth
    if with_truth:
        assert t["spurious"] == 0 and t["spurious_fraction_of_labels"] == 0.0 and t["within_bound"] is True
        assert "within the 1% bound" in audit.render_markdown(report)
    else:
        assert t["within_bound"] is None and "Not checked" in audit.render_markdown(report)


def test_cli_writes_markdown_json_and_png(tmp_path, truth, capsys):
    _, lp = _write(tmp_path)
    out = tmp_path / "out"
    assert (
        main(
            [
                "audit",
                str(lp),
                "--shards",
                str(tmp_path / "shards"),
                "--out",
                str(out),
                "--json",
                "--max-replans",
                "0",
                "--no-progress",
            ]
        )
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    written = json.loads((out / "audit.json").read_text())
    assert printed == written and written["splits"]["novel"]["target_blocks"]["spurious"] == 1
    assert (out / "causes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "# mofeas label audit" in (out / "audit.md").read_text()


# ----------------------------------------------------------------------------------------------------------
# budget noise


def test_budget_noise_is_nested_capped_and_zero_of_zero(tmp_path, truth, monkeypatch):
    rows = [ROWS[0]] + [ROWS[3]] * 5  # five path failures
    _, lp = _write(tmp_path, rows=rows)
    calls = []

    def scripted(
        job, settings, robot
    ):  # grasp 1 solves at 10x, grasp 2 at 100x, grasp 3 finds a path then collides
        calls.append((job[2], settings.planner.max_iterations, settings.planner.time_limit_s))
        i, budget = job[2], settings.planner.max_iterations
        if i == 1 or (i == 2 and budget >= 1_000_000):
            return {"feasible": True, "stage": "none", "iterations": 5}
        if i == 3:
            return {"feasible": False, "stage": "approach_collision", "iterations": 5}
        return {"feasible": False, "stage": "path", "iterations": budget}

    monkeypatch.setattr(audit, "_replan_one", scripted)
    b = audit.audit([lp], tmp_path / "shards")["splits"]["novel"]["budget_noise"]
    assert (b["path_failures"], b["replanned"], b["capped"]) == (5, 5, False)
    ten, hundred = b["factors"]
    assert (ten["max_iterations"], ten["flipped_to_feasible"], ten["path_found"], ten["run_now"]) == (
        100000,
        1,
        2,
        5,
    )
    assert ten["fraction_flipped"] == pytest.approx(0.2) and ten["time_limit_s"] == pytest.approx(300)
    assert (hundred["flipped_to_feasible"], hundred["path_found"], hundred["run_now"]) == (2, 3, 3)
    assert hundred["fraction_flipped"] == pytest.approx(0.4)
    assert sorted(i for i, budget, _ in calls if budget == 1_000_000) == [2, 4, 5]  # solved ones not re-run
    calls.clear()
    b = audit.audit([lp], tmp_path / "shards", max_replans=2)["splits"]["novel"]["budget_noise"]
    assert (b["replanned"], b["capped"]) == (2, True) and sorted({i for i, _, _ in calls}) == [1, 5]  # spread
    _, lp0 = _write(tmp_path / "none", rows=[ROWS[0], ROWS[4]])
    b = audit.audit([lp0], tmp_path / "none" / "shards")["splits"]["novel"]["budget_noise"]
    assert (b["path_failures"], b["replanned"]) == (0, 0) and b["factors"][0]["fraction_flipped"] is None
    assert "0 of 0" in audit.render_markdown(audit.audit([lp0], tmp_path / "none" / "shards"))


def test_replan_reproduces_the_labeller_with_the_file_seed(tmp_path, monkeypatch):
    """A real re-plan of grasp k alone must equal labelling the whole scene with the larger budget: same
    per-grasp seed (shard name, scene key, grasp index) and the file's settings."""
    monkeypatch.setattr(audit, "truth_object_meshes", lambda scene: None)
    from labelling_scenes import reachable_toy_scene

    points, ids, base, grasps = reachable_toy_scene()
    scene = io.ShardScene(
        7, "realsense", 0, points, ids, (ids >= 0).astype(np.uint8), base, [0, 0, 1, 0], grasps
    )
    settings = _settings(**{"planner.max_iterations": 20, "ik.max_restarts": 3})
    shard = io.write_shard(tmp_path / "shards" / "toy.h5", [scene], "train")
    small = audit.settings_from_json(settings)
    out = mofeas.label(
        points, ids, grasps, base, seed=3, shard_name=shard.name, scene_key="000000", settings=small
    )
    k = int(
        np.flatnonzero(out.failure_stage != io.FAILURE_STAGES.index("invalid_input"))[-1]
    )  # the last valid grasp: index > 0
    assert k > 0
    stage = np.where(np.arange(len(grasps)) == k, 3, out.failure_stage)
    feasible = np.where(np.arange(len(grasps)) == k, 0, out.feasible)
    cls = np.select(
        [feasible == 1, stage == 5, stage == 3],
        [Cause.NONE, Cause.INVALID_INPUT, Cause.BUDGET],
        Cause.KINEMATICS,
    )
    g = len(grasps)
    labels = io.SceneLabels(
        feasible,
        stage,
        out.iterations,
        out.seed,
        cause_class=cls,
        cause_link=np.full(g, -1),
        cause_object=np.full(g, -1),
        cause_step=np.full(g, -1),
        cause_q=np.full((g, 7), np.nan),
    )
    lp = io.write_labels(
        tmp_path / "labels" / "toy.labels.h5",
        shard,
        {"000000": labels},
        seed=3,
        max_iterations=20,
        settings=settings,
    )
    b = audit.audit([lp], tmp_path / "shards", budget_factors=[10])["splits"]["train"]["budget_noise"]
    big = audit.settings_from_json(settings)
    big.planner.max_iterations = 200
    big.planner.time_limit_s *= 10
    want = mofeas.label(
        points, ids, grasps, base, seed=3, shard_name=shard.name, scene_key="000000", settings=big
    )
    assert b["replanned"] == 1 and b["not_reproduced"] == (
        1 if io.FAILURE_STAGES[want.failure_stage[k]] in ("ik", "pregrasp_ik") else 0
    )
    assert b["factors"][0]["flipped_to_feasible"] == int(want.feasible[k])
    job = (audit._load_inputs([lp], tmp_path / "shards")[0], "000000", k)
    one = audit._replan_one(job, big, mofeas.load_panda())
    assert (one["seed"], one["stage"], one["iterations"]) == (
        int(labels.seed[k]),
        io.FAILURE_STAGES[want.failure_stage[k]],
        int(want.iterations[k]),
    )
    # a label file whose seeds are not the labeller's is refused before any re-plan
    labels.seed[k] += 1
    io.write_labels(lp, shard, {"000000": labels}, seed=3, max_iterations=20, settings=settings)
    with pytest.raises(audit.AuditError, match="not grasp_seed"):
        audit.audit([lp], tmp_path / "shards", budget_factors=[10])


# ----------------------------------------------------------------------------------------------------------
# settings and bad input


def test_settings_from_json_covers_every_field():
    text = _settings(
        **{
            "target_exclusion": "ball",
            "epsilon_m": 0.05,
            "planner.max_iterations": 123,
            "ik.max_restarts": 4,
            "approach_steps": 11,
            "use_table_plane": False,
        }
    )
    s = audit.settings_from_json(text)
    assert (
        s.target_exclusion,
        s.epsilon_m,
        s.planner.max_iterations,
        s.ik.max_restarts,
        s.approach_steps,
        s.use_table_plane,
    ) == ("ball", 0.05, 123, 4, 11, False)
    back = json.loads(s.to_json())
    want = json.loads(text)
    for key in set(want) - audit.SPEED_ONLY_SETTINGS:
        assert back[key] == want[key], key
    for bad, message in [
        ({"nope": 1}, "'nope' is not a LabelSettings field"),
        ({"planner": {"max_iterations": "x"}}, "expected an integer"),
        ({"target_exclusion": "cube"}, "target_exclusion"),
    ]:
        with pytest.raises(audit.AuditError, match=message):
            audit.settings_from_json(bad)


def _assert_refused(tmp_path, label_files, message, capsys):
    out = tmp_path / "refused"
    with pytest.raises(audit.AuditError, match=message):
        audit.audit(label_files, tmp_path / "shards", max_replans=0)
    rc = main(
        [
            "audit",
            *map(str, label_files),
            "--shards",
            str(tmp_path / "shards"),
            "--out",
            str(out),
            "--max-replans",
            "0",
            "--no-progress",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 3 and "mofeas audit: error:" in err and not out.exists(), (
        err
    )  # a bad input file (docs/cli.md)


def test_bad_input_is_refused_and_nothing_written(tmp_path, truth, capsys):
    shard_a, lp_a = _write(tmp_path)
    # v1 label file: no causes
    v1 = io.SceneLabels(*(np.array([r[k] for r in ROWS]) for k in range(2)), np.zeros(6), np.zeros(6))
    shard_v1 = io.write_shard(tmp_path / "shards" / "old.h5", [_scene()], "novel")
    lp_v1 = io.write_labels(
        tmp_path / "labels" / "old.labels.h5", shard_v1, {"000000": v1}, settings=_settings()
    )
    _assert_refused(tmp_path, [lp_v1], "schema v1 label file.*relabel with this version", capsys)
    # another rule mixed in
    _, lp_ball = _write(tmp_path, name="shard_b.h5", settings=_settings(target_exclusion="ball"))
    _assert_refused(tmp_path, [lp_a, lp_ball], "other rules or settings.*target_exclusion", capsys)
    # another budget mixed in
    _, lp_budget = _write(tmp_path, name="shard_c.h5", settings=_settings(**{"planner.max_iterations": 500}))
    _assert_refused(tmp_path, [lp_a, lp_budget], "other rules or settings.*max_iterations", capsys)
    # a label file of another shard: the shard changed after labelling
    _, lp_d = _write(tmp_path, name="shard_d.h5")
    io.write_shard(tmp_path / "shards" / "shard_d.h5", [_scene(), _scene()], "novel")
    _assert_refused(tmp_path, [lp_a, lp_d], "made from another shard.*shard_sha256", capsys)
    # a missing shard
    (tmp_path / "shards" / "shard_d.h5").unlink()
    _assert_refused(tmp_path, [lp_d], "shard_d.h5.*missing", capsys)
    # the same shard twice
    _assert_refused(tmp_path, [lp_a, lp_a], "second label file", capsys)
    # a label file that is not one
    (tmp_path / "junk.labels.h5").write_text("not hdf5")
    _assert_refused(tmp_path, [tmp_path / "junk.labels.h5"], "not an HDF5 file", capsys)
    # the good file still audits
    assert audit.audit([lp_a], tmp_path / "shards", max_replans=0)["splits"]["novel"]["labels"] == 6


def test_splits_are_reported_apart(tmp_path, truth):
    _, lp_a = _write(tmp_path, name="a.h5", split="seen")
    _, lp_b = _write(tmp_path, name="b.h5", split="novel", rows=ROWS[:2])
    report = audit.audit([lp_a, lp_b], tmp_path / "shards", max_replans=0)
    assert sorted(report["splits"]) == ["novel", "seen"]
    novel = report["splits"]["novel"]["target_blocks"]
    assert (novel["labels"], novel["real"], novel["spurious"]) == (2, 1, 0)
    assert novel["within_bound"] is True and report["splits"]["seen"]["target_blocks"]["spurious"] == 1
