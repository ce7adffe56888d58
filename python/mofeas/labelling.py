# SPDX-License-Identifier: Apache-2.0
"""The labelling oracle from Python: ``label()`` over the C++ core, and runners for the ``mofeas-label``
binary (used by ``mofeas label``): locally (:func:`run_command`) or as one Ray task per shard
(:func:`label_on_ray`)."""

from __future__ import annotations

import os
import pathlib
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence

import numpy as np

from mofeas import _core

#: Exit codes of ``mofeas-label``.
EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2  # a setting outside its valid range (named), before any work
EXIT_CORRUPT_SHARD = 3


# The grasp -> TCP rule has one home (labelling::tcp_pose, through mofeas.grasp); re-exported here for callers.
from mofeas.grasp import grasp_tcp_pose  # noqa: E402, F401


def _scene_args(
    robot, cloud_points, object_ids, grasps, base_pose, table_plane, seed, shard_name, scene_key, settings
) -> tuple:
    """The positional arguments of the scene-level bindings (label, cheap_checks), with defaults filled in."""
    from mofeas.robot import load_panda

    return (
        load_panda() if robot is None else robot,
        np.asarray(cloud_points, dtype=np.float64),
        np.asarray(object_ids),
        np.asarray(grasps, dtype=np.float64),
        np.asarray(base_pose, dtype=np.float64),
        None if table_plane is None else np.asarray(table_plane, dtype=np.float64),
        int(seed),
        shard_name,
        scene_key,
        default_settings() if settings is None else settings,
    )


def default_settings() -> _core.LabelSettings:
    """The labeller's default settings (10,000 RRT-Connect iterations, 10 cm standoff, 21 steps)."""
    return _core.LabelSettings()


def label(
    cloud_points,
    object_ids,
    grasps,
    base_pose,
    *,
    table_plane=(0.0, 0.0, 1.0, 0.0),
    seed: int = 0,
    shard_name: str = "",
    scene_key: str = "",
    settings=None,
    threads: int = 1,
    robot=None,
) -> _core.SceneLabels:
    """Labels the grasps of one scene with the four-stage RRT-Connect oracle.

    Args:
        cloud_points: [P, 3] scene cloud in the table frame.
        object_ids: [P] per-point object id (-1 table). The grasp's target is the points with its object
            id; ``settings.target_exclusion`` decides which of them stay obstacles (docs/labeller.md).
        grasps: [G, 17] GraspNet-1Billion rows in the table frame.
        base_pose: [4, 4] ``T_table_base``.
        table_plane: ``(n, d)`` in the table frame, or None for no table half-space.
        seed, shard_name, scene_key: the per-grasp seeds derive from these and the grasp index,
            exactly as in ``mofeas-label``, so a scene labelled here matches its label file.
        settings: a ``LabelSettings``; None for the defaults.
        threads: worker threads (the GIL is released).
        robot: a ``RobotModel``; None for the shipped Panda.

    Returns:
        a read-only ``SceneLabels`` with ``feasible`` bool [G], ``failure_stage`` uint8 [G] (see mofeas.io.FAILURE_STAGES),
        ``iterations`` int32 [G], ``seed`` uint64 [G], ``stage_seconds`` float64 [G, 4],
        ``trajectory_offsets`` int64 [G+1], ``trajectory`` [T, 7], ``messages`` (list of str), and the
        deciding causes ``cause_class`` uint8 [G] (``mofeas.io`` cause codes), ``cause_link`` int16 [G]
        (index into ``robot.link_names``, -1 none), ``cause_object`` int32 [G], ``cause_step`` int16 [G]
        and ``cause_q`` [G, 7] (NaN rows where none), and ``capped`` bool [G]: the grasp hit the per-grasp
        wall-clock cap (``settings.planner.time_limit_s``, all four stages) and is labelled infeasible at
        the stage it had reached, cause ``budget`` (a label that depends on the machine's speed).
    """
    return _core.label(
        *_scene_args(
            robot,
            cloud_points,
            object_ids,
            grasps,
            base_pose,
            table_plane,
            seed,
            shard_name,
            scene_key,
            settings,
        ),
        int(threads),
    )


def cheap_checks(
    cloud_points,
    object_ids,
    grasps,
    base_pose,
    *,
    table_plane=(0.0, 0.0, 1.0, 0.0),
    seed: int = 0,
    shard_name: str = "",
    scene_key: str = "",
    settings=None,
    robot=None,
) -> _core.CheapChecks:
    """The labeller's own cheap checks per grasp, without planning (the non-learned baseline):
    ``valid``, ``ik`` (grasp IK from home, as the labeller's first candidate), ``gripper_at_grasp`` and
    ``gripper_at_pregrasp`` (the gripper alone, free under the settings' target exclusion), bool [G] each.
    The baseline predicts feasible when all four hold (``baseline_score``)."""
    return _core.cheap_checks(
        *_scene_args(
            robot,
            cloud_points,
            object_ids,
            grasps,
            base_pose,
            table_plane,
            seed,
            shard_name,
            scene_key,
            settings,
        )
    )


def baseline_score(checks: _core.CheapChecks) -> np.ndarray:
    """1.0 where every cheap check passes, else 0.0 (a score for AUROC; ties are exact)."""
    return (checks.valid & checks.ik & checks.gripper_at_grasp & checks.gripper_at_pregrasp).astype(float)


def label_binary() -> pathlib.Path:
    """Finds the ``mofeas-label`` executable.

    Looks at ``$MOFEAS_LABEL_BINARY``, then next to the running interpreter (a ``pip install .``
    venv's bin), then ``PATH``, then the source tree's CMake build folders.

    Raises:
        FileNotFoundError: if none exists.
    """
    candidates: list[pathlib.Path] = []
    if os.environ.get("MOFEAS_LABEL_BINARY"):
        candidates.append(pathlib.Path(os.environ["MOFEAS_LABEL_BINARY"]))
    candidates.append(pathlib.Path(sys.executable).parent / "mofeas-label")
    found = shutil.which("mofeas-label")
    if found:
        candidates.append(pathlib.Path(found))
    repo = pathlib.Path(__file__).resolve().parents[2]
    for build in ("build/wheel", "build/dev", "build"):
        candidates.append(repo / build / "cpp" / "mofeas-label")
    for candidate in candidates:
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    raise FileNotFoundError(
        "mofeas-label not found (set MOFEAS_LABEL_BINARY, `pip install .`, or build with CMake); looked at "
        + ", ".join(str(c) for c in candidates)
    )


def labeller_options() -> list[dict]:
    """mofeas-label's option table (``mofeas-label --options-json``): name, takes_value, default, help, hidden.
    The binary is the one home of the labeller's options and defaults; ``mofeas label`` offers them."""
    import json

    out = subprocess.run(
        [str(label_binary()), "--options-json"], capture_output=True, text=True, check=True, timeout=60
    )
    return json.loads(out.stdout)


def label_on_ray(
    shards: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    extra_args: Sequence[str] = (),
    *,
    threads: int,
    max_retries: int = 3,
    address: str | None = None,
    num_cpus: int | None = None,
) -> int:
    """Labels ``shards`` as one Ray task per shard, each running ``mofeas-label`` on its shard with
    ``extra_args`` (mofeas-label options) and ``threads`` CPUs, retried up to ``max_retries`` times (a corrupt
    shard is not retried); returns the worst exit code. Per-grasp seeds depend only on (seed, shard name, scene
    key, grasp index), so the label files equal a local run's byte for byte. Joins the Ray cluster at
    ``address``, or starts a local Ray with ``num_cpus`` CPUs, unless Ray is already initialised.

    Like mofeas-label, the driver holds ``out_dir``'s lock for the whole run (each task labels its shard
    without it); a folder another run holds is refused (exit 1). Progress (shards done, labels/s) goes to
    stderr.

    Raises:
        ImportError: Ray is not installed (an optional dependency: ``pip install 'ray[default]'``).
    """
    import fcntl

    import ray

    binary = str(label_binary())
    out_dir = str(pathlib.Path(out_dir).resolve())
    extra = list(extra_args)
    pathlib.Path(out_dir).mkdir(parents=True, exist_ok=True)
    lock = open(pathlib.Path(out_dir) / ".mofeas-label.lock", "a")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.close()
        print(
            f"mofeas label: another run is writing to {out_dir} (it holds {lock.name}); wait for it or use "
            "another --out",
            file=sys.stderr,
        )
        return EXIT_ERROR
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)

    @ray.remote(num_cpus=threads, max_retries=max_retries, retry_exceptions=True)
    def label_shard(shard: str) -> int:
        import subprocess

        command = [binary, shard, "--out", out_dir, *extra, "--quiet", "--no-out-lock"]
        result = subprocess.run(command, check=False, capture_output=True, text=True)
        if result.returncode == EXIT_CORRUPT_SHARD:
            return result.returncode  # deterministic: retrying cannot help
        if result.returncode != 0:
            raise RuntimeError(
                f"mofeas-label failed on {shard} (exit {result.returncode}): {result.stderr[-2000:]}"
            )
        return 0

    try:
        import time

        from tqdm import tqdm

        from mofeas import io

        shards = [str(pathlib.Path(s).resolve()) for s in shards]
        futures = {label_shard.remote(s): s for s in shards}
        worst, labels, t0 = 0, 0, time.monotonic()
        pending = list(futures)
        # progress: shards done and labels/s (each finished shard's label count), as mofeas-label shows locally
        with tqdm(total=len(shards), desc="mofeas label (Ray)", unit="shard", file=sys.stderr) as bar:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                shard = futures[done[0]]
                try:
                    code = ray.get(done[0])
                except Exception as exc:
                    print(f"mofeas label: {shard}: {exc}", file=sys.stderr)
                    code = EXIT_ERROR
                if code == EXIT_CORRUPT_SHARD:
                    print(f"mofeas label: corrupt shard {shard}, skipped", file=sys.stderr)
                elif code == 0:
                    label_file = pathlib.Path(out_dir) / f"{pathlib.Path(shard).stem}.labels.h5"
                    try:
                        labels += sum(len(s.feasible) for s in io.read_labels(label_file).scenes.values())
                    except (OSError, ValueError):
                        pass  # a cascade file, or one another run replaced: progress only
                worst = max(worst, code)
                bar.set_postfix_str(
                    f"{labels} labels, {labels / max(time.monotonic() - t0, 1e-9):.1f} labels/s"
                )
                bar.update(1)
        print(f"mofeas label: {len(shards)} shard task(s) finished on Ray, {labels} labels", file=sys.stderr)
        return worst
    finally:
        if started_here:
            ray.shutdown()
        lock.close()


def label_command(
    shards: Sequence[str | os.PathLike],
    out_dir: str | os.PathLike,
    *,
    threads: int = 1,
    seed: int = 0,
    max_iterations: int = 10000,
    extra_args: Sequence[str] = (),
    binary: str | os.PathLike | None = None,
) -> list[str]:
    """The ``mofeas-label`` command line for these shards."""
    return [
        str(binary or label_binary()),
        *[str(s) for s in shards],
        "--out",
        str(out_dir),
        "--threads",
        str(threads),
        "--seed",
        str(seed),
        "--max-iterations",
        str(max_iterations),
        *extra_args,
    ]


def run_label_binary(shards, out_dir, **kwargs) -> int:
    """Runs ``mofeas-label`` to completion and returns its exit code; stderr (progress, summary) passes
    through.

    SIGINT, SIGTERM and SIGHUP to this process (Ctrl-C included) are passed to the labeller once: it keeps
    the finished shards and exits with 128 + the signal, which this returns. The labeller runs in its own
    session, so a terminal's Ctrl-C reaches it only through here (not twice, which would make it quit at
    once). Signals are forwarded only when called from the main thread (Python's rule for handlers).
    """
    return run_command(label_command(shards, out_dir, **kwargs))


def run_command(command: Sequence[str]) -> int:
    """Runs a ``mofeas-label`` command line to completion with :func:`run_label_binary`'s signal forwarding,
    and returns its exit code."""
    process = subprocess.Popen(list(command), start_new_session=True)

    def forward(signum, frame):
        if process.poll() is None:
            process.send_signal(signum)

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            previous[signum] = signal.signal(signum, forward)
    try:
        return process.wait()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
