# SPDX-License-Identifier: Apache-2.0
"""The labelling oracle: known-answer scenes through the bindings, and mofeas-label end to end
(determinism across threads, kill -9 + resume, SIGTERM, corrupt shards, Ray)."""

from __future__ import annotations

import os
import pathlib
import shutil
import signal
import subprocess
import time

import h5py
import mofeas
import numpy as np
import pytest
from labelling_scenes import (
    blob,
    box_shell,
    enclosed_goal_scene,
    plate,
    tabletop_scene,
    top_grasp,
    write_shard,
)
from mofeas import io, labelling

STAGE = {name: code for code, name in enumerate(io.FAILURE_STAGES)}


def _label_one(points, grasp, **kwargs):
    settings = labelling.default_settings()
    settings.keep_trajectory = True
    out = labelling.label(
        np.asarray(points, dtype=float).reshape(-1, 3),
        np.full(len(points), 3),
        grasp[None],
        np.eye(4),
        table_plane=kwargs.pop("table_plane", None),
        settings=settings,
        **kwargs,
    )
    return out


# ---- known answers (bindings) -------------------------------------------------------------------
def test_unobstructed_top_grasp_is_feasible_and_ends_at_the_grasp(panda):
    grasp = top_grasp([0.5, 0.0, 0.1])
    out = _label_one(np.zeros((0, 3)), grasp, seed=1, table_plane=(0.0, 0.0, 1.0, 0.0))
    assert out.feasible[0], io.FAILURE_STAGES[int(out.failure_stage[0])]
    assert out.failure_stage[0] == STAGE["none"]
    trajectory = out.trajectory
    np.testing.assert_allclose(trajectory[0], mofeas.HOME, atol=1e-6)
    # Independent FK check: the last waypoint puts the TCP at t + (depth - 0.0095) * x.
    tcp = panda.fk(trajectory[-1:])[0]
    expected = np.array([0.5, 0.0, 0.1]) + (0.02 - 0.0095) * np.array([0.0, 0.0, -1.0])
    np.testing.assert_allclose(tcp[:3, 3], expected, atol=2e-3)
    assert tcp[:3, 2] @ np.array([0.0, 0.0, -1.0]) > 0.999  # TCP z = approach


def test_beyond_reach_fails_ik():
    out = _label_one(np.zeros((0, 3)), top_grasp([1.4, 0.0, 0.1]), table_plane=(0.0, 0.0, 1.0, 0.0))
    assert not out.feasible[0]
    assert out.failure_stage[0] == STAGE["ik"]
    assert out.iterations[0] == 0


def test_grasp_inside_closed_box_fails_at_pregrasp_ik():
    # The 30 cm box also encloses the 10 cm pre-grasp: any arm configuration reaching it crosses the lid.
    box = box_shell([0.35, -0.15, 0.0], [0.65, 0.15, 0.30], 0.01)
    out = _label_one(box, top_grasp([0.5, 0.0, 0.08]))
    assert not out.feasible[0]
    assert out.failure_stage[0] == STAGE["pregrasp_ik"]


def test_blocked_approach_corridor_fails_at_approach():
    lid = plate((0.42, 0.58), (-0.12, 0.12), 0.145)  # 4.5 cm above the grasp point, below the pre-grasp
    out = _label_one(lid, top_grasp([0.5, 0.0, 0.1]))
    assert not out.feasible[0]
    assert out.failure_stage[0] == STAGE["approach_collision"]
    assert out.iterations[0] >= 1  # the path stage ran (and succeeded) first


def test_empty_scenes_and_zero_grasps(binary, tmp_path):
    path = write_shard(
        tmp_path / "empty.h5",
        [
            {"grasps": np.zeros((0, 17))},
            {"points": blob([0.5, 0.2, 0.03], 0.03), "grasps": np.zeros((0, 17))},
            {"points": blob([0.5, 0.3, 0.03], 0.02), "grasps": top_grasp([0.5, 0.0, 0.1])[None]},
        ],
    )
    _run(binary, [path], tmp_path / "out")
    labels = io.read_labels(tmp_path / "out" / "empty.labels.h5")
    assert [len(labels.scenes[k].feasible) for k in sorted(labels.scenes)] == [0, 0, 1]
    assert labels.scenes["000002"].feasible[0] == 1
    # Grasps with an empty cloud break the schema ("P may be 0 only if the scene has no objects").
    bad = write_shard(tmp_path / "bad.h5", [{"grasps": top_grasp([0.5, 0.0, 0.1])[None]}])
    result = _run(binary, [bad], tmp_path / "out", check=False)
    assert (
        result.returncode == labelling.EXIT_CORRUPT_SHARD
        and "empty cloud in a scene with grasps" in result.stderr
    )


def _transform_grasp(T, row):
    out = row.copy()
    rotation = T[:3, :3] @ row[4:13].reshape(3, 3)
    out[4:13] = rotation.reshape(-1)
    out[13:16] = T[:3, :3] @ row[13:16] + T[:3, 3]
    return out


@pytest.mark.parametrize(
    "yaw, shift", [(0.0, (0.0, 0.0, 0.0)), (np.pi / 2, (0.3, -0.2, 0.0)), (-2.0, (-0.4, 0.1, 0.0))]
)
def test_known_answers_hold_in_any_table_frame(yaw, shift):
    # The same scenes with the robot base placed anywhere on the table (T_table_base): points, grasps
    # and the table plane must all be mapped by inv(base_pose).
    T = np.eye(4)
    T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = shift
    lid = plate((0.42, 0.58), (-0.12, 0.12), 0.145)
    table = plate((0.2, 0.8), (-0.4, 0.4), 0.0, 0.02)  # table points: replaced by the plane
    cases = [
        (np.zeros((0, 3)), top_grasp([0.5, 0.0, 0.1]), "none"),
        (np.zeros((0, 3)), top_grasp([1.4, 0.0, 0.1]), "ik"),
        (lid, top_grasp([0.5, 0.0, 0.1]), "approach_collision"),
        (np.zeros((0, 3)), top_grasp([0.5, 0.0, 0.005]), "approach_collision"),
    ]  # fingertips in the table
    for points, grasp, expected in cases:
        cloud = np.concatenate([points, table])
        ids = np.concatenate([np.full(len(points), 3), np.full(len(table), -1)])
        cloud_t = cloud @ T[:3, :3].T + T[:3, 3]
        out = labelling.label(
            cloud_t, ids, _transform_grasp(T, grasp)[None], T, table_plane=(0.0, 0.0, 1.0, 0.0)
        )
        assert io.FAILURE_STAGES[int(out.failure_stage[0])] == expected, (yaw, expected)


def test_invalid_grasp_rows_are_labelled_not_raised():
    wide = top_grasp([0.5, 0.0, 0.1], width=0.12)
    nan = top_grasp([0.5, 0.0, 0.1])
    nan[14] = np.nan
    out = labelling.label(np.zeros((0, 3)), np.zeros(0), np.stack([wide, nan]), np.eye(4))
    assert list(out.failure_stage) == [STAGE["invalid_input"]] * 2
    assert "width" in out.messages[0]


def test_bad_arrays_raise_named_errors():
    with pytest.raises(ValueError, match="grasps"):
        labelling.label(np.zeros((0, 3)), np.zeros(0), np.zeros((2, 16)), np.eye(4))
    with pytest.raises(ValueError, match="cloud_points"):
        labelling.label(np.full((1, 3), np.nan), np.zeros(1), np.zeros((0, 17)), np.eye(4))


# ---- mofeas-label end to end -------------------------------------------------------------------
@pytest.fixture(scope="module")
def binary():
    return labelling.label_binary()


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    """Three small tabletop shards (2 scenes x 12 grasps each)."""
    root = tmp_path_factory.mktemp("shards")
    rng = np.random.default_rng(3)
    return [write_shard(root / f"shard{i}.h5", [tabletop_scene(rng), tabletop_scene(rng)]) for i in range(3)]


def _run(binary, shards, out, *extra, threads=1, check=True):
    command = labelling.label_command(
        shards,
        out,
        threads=threads,
        seed=7,
        max_iterations=2000,
        extra_args=["--quiet", *extra],
        binary=binary,
    )
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    if check:
        assert result.returncode == 0, result.stderr
    return result


def _bytes(directory: pathlib.Path, pattern: str = "*.labels.h5") -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.glob(pattern))}


@pytest.fixture(scope="module")
def reference(binary, shards, tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    result = _run(binary, shards, out, "--trajectories", threads=1)
    assert "positive rate" in result.stderr
    return out


def test_threads_1_and_2_give_identical_label_files(binary, shards, reference, tmp_path):
    _run(binary, shards, tmp_path, "--trajectories", threads=2)
    assert _bytes(tmp_path) == _bytes(reference)
    assert len(_bytes(reference)) == 3
    assert len(list(tmp_path.glob("*.timings.h5"))) == 3


def test_label_files_read_back_and_match_the_bindings(shards, reference):
    labels = io.read_labels(io.label_file_path(shards[0], reference))
    assert labels.shard == "shard0.h5"
    assert labels.seed == 7 and labels.max_iterations == 2000
    assert labels.settings["planner"]["max_iterations"] == 2000
    settings = labelling.default_settings()
    settings.planner.max_iterations = 2000
    settings.keep_trajectory = True
    with h5py.File(shards[0], "r") as f:
        for key in sorted(f["scenes"]):
            g = f["scenes"][key]
            out = labelling.label(
                g["points"][()],
                g["object_ids"][()],
                g["grasps"][()],
                g["robot_base_pose"][()],
                table_plane=g["table_plane"][()],
                seed=7,
                shard_name="shard0.h5",
                scene_key=key,
                settings=settings,
            )
            scene = labels.scenes[key]
            np.testing.assert_array_equal(out.feasible.astype(np.uint8), scene.feasible)
            np.testing.assert_array_equal(out.failure_stage, scene.failure_stage)
            np.testing.assert_array_equal(out.iterations, scene.iterations)
            np.testing.assert_array_equal(out.seed, scene.seed)
            assert scene.stage_seconds.shape == (len(scene.feasible), 4)
            for i in np.flatnonzero(scene.feasible):
                np.testing.assert_allclose(
                    scene.trajectory(i),
                    out.trajectory[out.trajectory_offsets[i] : out.trajectory_offsets[i + 1]],
                    atol=1e-6,
                )


def test_label_files_written_from_python_are_accepted_by_mofeas_label(binary, shards, reference, tmp_path):
    theirs = io.read_labels(io.label_file_path(shards[0], reference), shards[0])
    ours = io.write_labels(
        io.label_file_path(shards[0], tmp_path),
        shards[0],
        theirs.scenes,
        seed=theirs.seed,
        max_iterations=theirs.max_iterations,
        settings=theirs.settings_json,
    )
    written = ours.read_bytes()
    command = labelling.label_command(
        [shards[0]],
        tmp_path,
        threads=1,
        seed=7,
        max_iterations=2000,
        extra_args=["--trajectories"],
        binary=binary,
    )
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0 and "done already" in result.stderr, result.stderr
    assert ours.read_bytes() == written  # skipped, not relabelled
    # A different seed is not the same work: the labeller redoes the shard.
    io.write_labels(
        ours, shards[0], theirs.scenes, seed=8, max_iterations=2000, settings=theirs.settings_json
    )
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0 and "done already" not in result.stderr, result.stderr
    assert ours.read_bytes() == io.label_file_path(shards[0], reference).read_bytes()


def test_kill_9_then_resume_gives_identical_files(binary, shards, reference, tmp_path):
    command = labelling.label_command(
        shards,
        tmp_path,
        threads=1,
        seed=7,
        max_iterations=2000,
        extra_args=["--quiet", "--trajectories"],
        binary=binary,
    )
    process = subprocess.Popen(command, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob("*.labels.h5")) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.01)
    process.send_signal(signal.SIGKILL)
    process.wait()
    # Whatever is there now is complete: every label file reads back.
    for path in tmp_path.glob("*.labels.h5"):
        io.read_labels(path)
    stale = tmp_path / "shard2.labels.h5.tmp-999999999"  # as a kill -9 mid-write leaves it
    stale.write_bytes(b"partial")
    result = _run(binary, shards, tmp_path, "--trajectories")
    assert _bytes(tmp_path) == _bytes(reference)
    assert not stale.exists()  # a dead writer's temporary file is cleaned up
    # A third run verifies and skips every shard; a damaged output is redone.
    result = subprocess.run(
        labelling.label_command(
            shards,
            tmp_path,
            threads=1,
            seed=7,
            max_iterations=2000,
            extra_args=["--trajectories"],
            binary=binary,
        ),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0 and result.stderr.count("done already") == 3
    damaged = tmp_path / "shard1.labels.h5"
    damaged.write_bytes(damaged.read_bytes()[:200])
    _run(binary, shards, tmp_path, "--trajectories")
    assert _bytes(tmp_path) == _bytes(reference)


def test_another_rule_is_other_work_and_the_paper_rule_is_deterministic_too(
    binary, shards, reference, tmp_path
):
    """Resume compares the rule: the default (jaw) run's --out given the paper's rule redoes every shard, and
    its files record that rule. The paper's rule gives byte-identical files with 1 or 2 threads and after
    kill -9 + resume, as the default does (the tests above)."""
    ball = ["--trajectories", "--target-exclusion", "ball", "--epsilon-m", "0.03"]
    redone = tmp_path / "redone"
    shutil.copytree(reference, redone)
    command = labelling.label_command(
        shards, redone, threads=1, seed=7, max_iterations=2000, extra_args=ball, binary=binary
    )
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0 and "done already" not in result.stderr, result.stderr
    for shard in shards:
        settings = io.read_labels(io.label_file_path(shard, redone)).settings
        assert settings["target_exclusion"] == "ball" and settings["epsilon_m"] == 0.03
        assert io.read_labels(io.label_file_path(shard, reference)).settings["target_exclusion"] == "jaw"
    two = tmp_path / "two"
    _run(binary, shards, two, *ball, threads=2)
    assert _bytes(two) == _bytes(redone) and len(_bytes(two)) == 3
    killed = tmp_path / "killed"
    process = subprocess.Popen(
        labelling.label_command(
            shards,
            killed,
            threads=1,
            seed=7,
            max_iterations=2000,
            extra_args=["--quiet", *ball],
            binary=binary,
        ),
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while not list(killed.glob("*.labels.h5")) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.01)
    process.send_signal(signal.SIGKILL)
    process.wait()
    _run(binary, shards, killed, *ball)
    assert _bytes(killed) == _bytes(redone)


def test_sigterm_keeps_finished_shards_and_exits_nonzero(binary, tmp_path):
    rng = np.random.default_rng(11)
    big = write_shard(
        tmp_path / "big.h5", [tabletop_scene(rng, n_objects=4, grasps_per_object=25) for _ in range(3)]
    )
    small = write_shard(tmp_path / "small.h5", [tabletop_scene(rng, n_objects=1, grasps_per_object=2)])
    out = tmp_path / "out"
    command = labelling.label_command(
        [small, big], out, threads=1, seed=1, max_iterations=10000, binary=binary
    )
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "small.labels.h5").exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=120)
    if process.returncode == 0:
        pytest.skip("the big shard finished before SIGTERM arrived")
    assert process.returncode == 128 + signal.SIGTERM, stderr
    assert "interrupted" in stderr
    io.read_labels(out / "small.labels.h5")  # the finished shard was kept
    assert not (out / "big.labels.h5").exists()  # the unfinished one was not marked done
    assert not list(out.glob("*.tmp-*"))


def _cpu_seconds(pid: int) -> float:
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_run_within_5_s_whatever_is_in_flight(binary, tmp_path, signum):
    """Issue 15 item 3: a grasp whose plan would run for hours (10^8 iterations, no time cap, an enclosed
    pre-grasp) is abandoned when the signal arrives: mofeas-label exits 128 + signal within 5 s and writes no
    label file for the unfinished shard, so a resume redoes it."""
    shard = write_shard(tmp_path / "slow.h5", [enclosed_goal_scene()])
    out = tmp_path / "out"
    command = labelling.label_command(
        [shard],
        out,
        threads=1,
        max_iterations=100_000_000,
        binary=binary,
        extra_args=["--time-limit-s", "1e9"],
    )
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        # in flight: 1.5 s of CPU is three times the 10,000-iteration budget of this query
        while process.poll() is None and _cpu_seconds(process.pid) < 1.5 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert process.poll() is None, process.communicate()[1]
        process.send_signal(signum)
        sent = time.monotonic()
        _, stderr = process.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 128 + signum, stderr
    assert took <= 5.0, f"exit took {took:.1f} s after the signal"
    assert "interrupted" in stderr and "unfinished" in stderr
    assert not (out / "slow.labels.h5").exists() and not list(out.glob("*.tmp-*"))


def test_the_wall_clock_cap_bounds_the_whole_grasp(binary, tmp_path):
    """--time-limit-s caps a grasp over all four stages: the enclosed pre-grasp with 10^8 iterations stops at
    the cap as a path failure (far short of its budget); a cap too small for the IK stages stops the grasp
    there. Either is labelled infeasible with cause `budget`, flagged `capped`, and counted in the summary."""
    scene = enclosed_goal_scene()
    settings = labelling.default_settings()
    settings.planner.max_iterations = 100_000_000
    settings.planner.time_limit_s = 0.5
    args = (scene["points"], scene["object_ids"], scene["grasps"], np.eye(4))
    out = labelling.label(*args, table_plane=scene["table_plane"], settings=settings)
    assert out.capped[0] and not out.feasible[0]
    assert io.FAILURE_STAGES[int(out.failure_stage[0])] == "path"
    assert 0 < out.iterations[0] < 100_000_000
    assert io.CAUSE_CLASSES[int(out.cause_class[0])] == "budget"

    settings.planner.time_limit_s = 1e-9  # passes before the first IK candidate is tried
    out = labelling.label(*args, table_plane=scene["table_plane"], settings=settings)
    assert out.capped[0] and io.FAILURE_STAGES[int(out.failure_stage[0])] == "ik"
    assert out.iterations[0] == 0 and io.CAUSE_CLASSES[int(out.cause_class[0])] == "budget"

    uncapped = labelling.label(*args, table_plane=scene["table_plane"], settings=labelling.default_settings())
    assert not uncapped.capped[0] and uncapped.iterations[0] == 10_000

    shard = write_shard(tmp_path / "slow.h5", [scene])
    result = subprocess.run(
        labelling.label_command(
            [shard],
            tmp_path / "out",
            max_iterations=100_000_000,
            binary=binary,
            extra_args=["--time-limit-s", "0.5"],
        ),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "1 grasps hit the per-grasp wall-clock cap" in result.stderr


def test_a_thread_the_os_refuses_is_a_named_error_exit_1(binary, tmp_path):
    """Issue 15 item 4: with 4 GB thread stacks under a 6 GB address-space limit the OS refuses a thread
    (the progress thread or a worker, depending on the binary's own size): mofeas-label names the failure and
    exits 1; it does not abort (rc 134) and writes no label file."""
    shard = write_shard(tmp_path / "s.h5", [tabletop_scene(np.random.default_rng(0), 2, 2)])
    command = " ".join(labelling.label_command([shard], tmp_path / "out", threads=2, binary=binary))
    result = subprocess.run(
        ["bash", "-c", f"ulimit -s 4000000 && ulimit -v 6000000 && exec {command}"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 1, result.stderr
    assert "cannot start" in result.stderr and "a memory or process limit" in result.stderr
    assert "terminate" not in result.stderr
    assert not list((tmp_path / "out").glob("*.labels.h5")) and not list((tmp_path / "out").glob("*.tmp-*"))


def test_corrupt_shard_is_reported_by_name_and_skipped(binary, shards, reference, tmp_path):
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(shards[0].read_bytes()[:1000])
    wrong = tmp_path / "wrong_schema.h5"
    wrong.write_bytes(shards[0].read_bytes())
    with h5py.File(wrong, "r+") as f:
        f.attrs["schema_version"] = 3
    out = tmp_path / "out"
    result = _run(binary, [truncated, shards[1], wrong], out, "--trajectories", check=False)
    assert result.returncode == labelling.EXIT_CORRUPT_SHARD
    assert str(truncated) in result.stderr and str(wrong) in result.stderr
    assert "attribute 'schema_version': 3, this reader supports 1 and 2" in result.stderr
    assert _bytes(out) == {"shard1.labels.h5": _bytes(reference)["shard1.labels.h5"]}


def test_python_cli_local_mode_matches(shards, reference, tmp_path):
    from mofeas import cli

    code = cli.main(
        [
            "label",
            *[str(s) for s in shards],
            "--out",
            str(tmp_path),
            "--threads",
            "2",
            "--seed",
            "7",
            "--max-iterations",
            "2000",
            "--trajectories",
        ]
    )
    assert code == 0
    assert _bytes(tmp_path) == _bytes(reference)


@pytest.mark.slow
def test_ray_tasks_match_the_local_run(shards, reference, tmp_path, capsys):
    import ray
    from mofeas import cli

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        code = cli.main(
            [
                "label",
                *map(str, shards),
                "--out",
                str(tmp_path),
                "--ray",
                "--threads",
                "1",
                "--seed",
                "7",
                "--max-iterations",
                "2000",
                "--trajectories",
                "--max-retries",
                "2",
            ]
        )
        assert code == 0
    finally:
        ray.shutdown()
    assert _bytes(tmp_path) == _bytes(reference)
    err = capsys.readouterr().err
    assert (
        "3 shard task(s) finished on Ray, 72 labels" in err and "labels/s" in err
    )  # progress: shards, labels/s


def test_a_shard_that_crashes_libhdf5_is_reported_not_fatal(binary, shards, tmp_path):
    # A variable-length string attribute (h5py's default) points into the global heap by (length,
    # collection address, object index). An out-of-range index makes libhdf5 1.10 read out of bounds
    # (a segfault found by the fuzz test below); mofeas-label validates each shard in a child process.
    import struct

    data = bytearray(shards[1].read_bytes())
    heap = data.find(b"GCOL")
    reference = next(
        i
        for i in range(len(data) - 16)
        if struct.unpack_from("<Q", data, i + 4)[0] == heap and 0 < struct.unpack_from("<I", data, i)[0] < 64
    )
    struct.pack_into("<I", data, reference + 12, struct.unpack_from("<I", data, reference + 12)[0] + 0x10000)
    broken = tmp_path / "heap.h5"
    broken.write_bytes(bytes(data))
    result = _run(binary, [broken, shards[0]], tmp_path / "out", check=False)
    assert result.returncode == labelling.EXIT_CORRUPT_SHARD, result.stderr
    assert f"corrupt shard {broken}" in result.stderr
    assert (tmp_path / "out" / "shard0.labels.h5").exists()  # the run went on


# ---- fuzzed shards through the C++ reader ---------------------------------------------------------
from hypothesis import HealthCheck, given  # noqa: E402
from hypothesis import settings as hsettings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@hsettings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@pytest.mark.slow
@given(data=st.data())
def test_fuzzed_shards_are_rejected_by_name_never_crash(binary, shards, tmp_path_factory, data):
    original = shards[2].read_bytes()
    mode = data.draw(st.sampled_from(["truncate", "flip"]))
    if mode == "truncate":
        mutated = original[: data.draw(st.integers(0, len(original) - 1))]
    else:
        buffer = bytearray(original)
        for offset, bit in data.draw(
            st.lists(st.tuples(st.integers(0, len(buffer) - 1), st.integers(0, 7)), min_size=1, max_size=8)
        ):
            buffer[offset] ^= 1 << bit
        mutated = bytes(buffer)
    root = tmp_path_factory.mktemp("fuzz")
    path = root / "fuzzed.h5"
    path.write_bytes(mutated)
    # A short probe timeout: libhdf5 can loop forever on some corrupt files; those must be reported too.
    result = _run(binary, [path], root / "out", "--probe-timeout", "5", check=False)
    assert result.returncode in (0, labelling.EXIT_CORRUPT_SHARD), result.stderr  # never a crash (< 0)
    if result.returncode == labelling.EXIT_CORRUPT_SHARD:
        assert (
            f"corrupt shard {path}" in result.stderr or f"shard {path} could not be labelled" in result.stderr
        )
        assert not (root / "out" / "fuzzed.labels.h5").exists()
    else:
        io.read_labels(root / "out" / "fuzzed.labels.h5")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_mofeas_label_cli_passes_signals_to_the_labeller_and_leaves_no_orphan(tmp_path, signum):
    """`mofeas label` (the Python CLI) forwards SIGINT/SIGTERM to mofeas-label once and exits with its
    128 + signal; no labeller keeps running after it."""
    import sys

    rng = np.random.default_rng(12)
    small = write_shard(tmp_path / "small.h5", [tabletop_scene(rng, n_objects=1, grasps_per_object=2)])
    # ~4,000 grasps: seconds of work after the small shard, so the signal always lands mid-run.
    big = write_shard(
        tmp_path / "big.h5", [tabletop_scene(rng, n_objects=4, grasps_per_object=25) for _ in range(40)]
    )
    out = tmp_path / "out_cli"
    cli = pathlib.Path(sys.executable).parent / "mofeas"  # the console script of this environment
    assert cli.exists(), cli
    process = subprocess.Popen(
        [str(cli), "label", str(small), str(big), "--out", str(out), "--threads", "1", "--seed", "1"],
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not (out / "small.labels.h5").exists() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.01)
    time.sleep(0.3)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 128 + signum, stderr  # not 0 (swallowed) nor -signum (the CLI killed alone)
    assert "interrupted" in stderr
    left = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True, check=False)
    assert left.stdout.strip() == "", f"labeller still running: {left.stdout}"
    io.read_labels(out / "small.labels.h5")  # the finished shard was kept
    assert not (out / "big.labels.h5").exists()


def test_a_failed_label_write_exits_1_naming_the_file_and_never_crashes(binary, tmp_path):
    """A full disk (here a file-size limit: writes past it fail with EFBIG, as ENOSPC would) while writing a
    label file: mofeas-label names the file and the reason and exits 1. It used to segfault at exit (rc 139)
    in HDF5's clean-up of the half-closed file."""
    import resource

    rng = np.random.default_rng(13)
    shard = write_shard(
        tmp_path / "shard.h5", [tabletop_scene(rng, n_objects=3, grasps_per_object=20) for _ in range(3)]
    )
    out = tmp_path / "out"

    def limit_file_size():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write, not a killed process
        resource.setrlimit(resource.RLIMIT_FSIZE, (12000, 12000))

    command = labelling.label_command(
        [shard], out, threads=1, seed=1, max_iterations=2000, binary=binary, extra_args=["--trajectories"]
    )
    result = subprocess.run(command, capture_output=True, text=True, check=False, preexec_fn=limit_file_size)
    assert result.returncode == labelling.EXIT_ERROR, (result.returncode, result.stderr)
    assert "shard.labels.h5" in result.stderr and "File too large" in result.stderr, result.stderr
    assert not (out / "shard.labels.h5").exists()  # nothing marked done
    assert not list(out.glob("*.tmp-*"))  # the partial file was removed


def test_settings_json_has_sorted_keys_and_exact_numbers():
    """The label files' `settings` attribute (LabelSettings.to_json, built with nlohmann::json): keys sorted at
    every level, no spaces, and each number the shortest text that parses back to the same double."""
    import json

    from mofeas import _core

    s = _core.LabelSettings()
    s.epsilon_m = 0.1 + 0.2  # 0.30000000000000004: needs all 17 digits
    s.planner.time_limit_s = 7.0
    text = s.to_json()
    data = json.loads(text)
    assert text == json.dumps(data, sort_keys=True, separators=(",", ":"))
    assert data["epsilon_m"] == 0.1 + 0.2
    assert data["planner"]["time_limit_s"] == 7.0
    assert "leaf_test" not in data  # a speed setting: the labels are the same either way
