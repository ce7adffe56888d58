# SPDX-License-Identifier: Apache-2.0
"""``mofeas label SHARDS --out DIR [--threads N] [--ray [--address ADDR]]``.

Local mode runs the C++ ``mofeas-label`` binary over all shards. ``--ray`` runs one Ray task per
shard, each calling the same binary on its shard, with retries; per-grasp seeds depend only on
(seed, shard name, scene key, grasp index), so the label files equal a local run's byte for byte.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from mofeas import labelling


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("shards", nargs="+", help="shard files (.h5)")
    parser.add_argument("--out", required=True, help="output directory for the label files")
    parser.add_argument("--threads", type=int, default=1, help="threads (local) or CPUs per Ray task")
    parser.add_argument("--seed", type=int, default=0, help="run seed")
    parser.add_argument("--max-iterations", type=int, default=10000, help="RRT-Connect iteration budget")
    parser.add_argument("--trajectories", action="store_true", help="store joint trajectories")
    parser.add_argument("--ray", action="store_true", help="one Ray task per shard")
    parser.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray)")
    parser.add_argument("--max-retries", type=int, default=3, help="Ray retries per failed shard task")
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of a locally started Ray")
    parser.add_argument(
        "--labeller-arg", action="append", default=[], help="extra argument passed to mofeas-label (repeatable)"
    )


def _extra(args: argparse.Namespace) -> list[str]:
    return (["--trajectories"] if args.trajectories else []) + list(args.labeller_arg)


def run_ray(args: argparse.Namespace) -> int:
    """One Ray task per shard; returns the worst exit code."""
    import ray

    import fcntl

    binary = str(labelling.label_binary())
    out_dir = str(pathlib.Path(args.out).resolve())
    extra = _extra(args)
    # The driver holds --out's lock for the whole run (as mofeas-label does), and each task labels its own
    # shard without it.
    pathlib.Path(out_dir).mkdir(parents=True, exist_ok=True)
    lock = open(pathlib.Path(out_dir) / ".mofeas-label.lock", "a")  # noqa: SIM115 - held until the run ends
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.close()
        print(f"mofeas label: another run is writing to {out_dir} (it holds {lock.name}); wait for it or use "
              "another --out", file=sys.stderr)
        return labelling.EXIT_ERROR
    started_here = not ray.is_initialized()
    if started_here:
        if args.address:
            ray.init(address=args.address, log_to_driver=False)
        else:
            ray.init(num_cpus=args.num_cpus, include_dashboard=False, log_to_driver=False)

    @ray.remote(num_cpus=args.threads, max_retries=args.max_retries, retry_exceptions=True)
    def label_shard(shard: str) -> int:
        import subprocess

        command = labelling.label_command(
            [shard], out_dir, threads=args.threads, seed=args.seed, max_iterations=args.max_iterations,
            extra_args=[*extra, "--quiet", "--no-out-lock"], binary=binary,
        )
        result = subprocess.run(command, check=False, capture_output=True, text=True)
        if result.returncode == labelling.EXIT_CORRUPT_SHARD:
            return result.returncode  # deterministic: retrying cannot help
        if result.returncode != 0:
            raise RuntimeError(f"mofeas-label failed on {shard} (exit {result.returncode}): {result.stderr[-2000:]}")
        return 0

    try:
        shards = [str(pathlib.Path(s).resolve()) for s in args.shards]
        futures = {label_shard.remote(s): s for s in shards}
        worst = 0
        for future, shard in futures.items():
            try:
                code = ray.get(future)
            except Exception as exc:  # noqa: BLE001 - reported per shard, the run goes on
                print(f"mofeas label: {shard}: {exc}", file=sys.stderr)
                code = labelling.EXIT_ERROR
            if code == labelling.EXIT_CORRUPT_SHARD:
                print(f"mofeas label: corrupt shard {shard}, skipped", file=sys.stderr)
            worst = max(worst, code)
        print(f"mofeas label: {len(shards)} shard task(s) finished on Ray", file=sys.stderr)
        return worst
    finally:
        if started_here:
            ray.shutdown()
        lock.close()


def run(args: argparse.Namespace) -> int:
    if args.ray:
        return run_ray(args)
    return labelling.run_label_binary(
        args.shards, args.out, threads=args.threads, seed=args.seed, max_iterations=args.max_iterations,
        extra_args=_extra(args),
    )
