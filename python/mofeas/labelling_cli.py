# SPDX-License-Identifier: Apache-2.0
"""``mofeas label SHARDS --out DIR [mofeas-label options] [--ray [--address ADDR]]``.

Takes every ``mofeas-label`` option, with its defaults (read from the binary: one home), and passes the ones
given on to it. Local mode runs the C++ ``mofeas-label`` binary over all shards. ``--ray`` runs one Ray task per
shard, each calling the same binary on its shard, with retries; per-grasp seeds depend only on
(seed, shard name, scene key, grasp index), so the label files equal a local run's byte for byte.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from mofeas import labelling

#: Options of ``mofeas label`` itself; every other one is mofeas-label's.
_OWN = {"--out", "--no-out-lock"}


def labeller_options() -> list[dict]:
    """mofeas-label's option table (``mofeas-label --options-json``): name, takes_value, default, help. The
    binary is the one home of the labeller's options and defaults; ``mofeas label`` offers exactly these."""
    import json
    import subprocess

    out = subprocess.run(
        [str(labelling.label_binary()), "--options-json"],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    return [o for o in json.loads(out.stdout) if o["name"] not in _OWN]


def _dest(name: str) -> str:
    return "labeller_" + name.lstrip("-").replace("-", "_")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("shards", nargs="+", help="shard files (.h5)")
    parser.add_argument("--out", required=True, help="output directory for the label files")
    parser.add_argument("--ray", action="store_true", help="one Ray task per shard")
    parser.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray)")
    parser.add_argument("--max-retries", type=int, default=3, help="Ray retries per failed shard task")
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of a locally started Ray")
    group = parser.add_argument_group(
        "labeller options",
        "mofeas-label's own options, passed to it unchanged; an option left out takes "
        "mofeas-label's default (shown). With --ray, --threads is also each task's CPU count.",
    )
    try:
        options = labeller_options()
    except Exception as exc:
        parser.epilog = f"(mofeas-label's options could not be listed: {exc})"
        return
    parser.set_defaults(_labeller_options=options)
    for o in options:
        default = f" (default: {o['default']})" if o["default"] else ""
        shown = argparse.SUPPRESS if o.get("hidden") else f"{o['help']}{default}"  # old names stay, unlisted
        if o["takes_value"]:
            group.add_argument(o["name"], dest=_dest(o["name"]), default=None, metavar="VALUE", help=shown)
        else:
            shown = argparse.SUPPRESS if o.get("hidden") else o["help"]
            group.add_argument(o["name"], dest=_dest(o["name"]), action="store_true", help=shown)


def forwarded(args: argparse.Namespace) -> list[str]:
    """The labeller options given on the command line, as mofeas-label arguments (the rest keep its defaults)."""
    out: list[str] = []
    for o in getattr(args, "_labeller_options", []):
        value = getattr(args, _dest(o["name"]), None)
        if o["takes_value"] and value is not None:
            out += [o["name"], str(value)]
        elif not o["takes_value"] and value:
            out.append(o["name"])
    return out


def _threads(args: argparse.Namespace) -> int:
    value = getattr(args, "labeller_threads", None)
    if value is None:
        value = next(o["default"] for o in args._labeller_options if o["name"] == "--threads")
    return int(value)


def run_ray(args: argparse.Namespace) -> int:
    """One Ray task per shard; returns the worst exit code."""
    import fcntl

    try:
        import ray
    except ImportError:
        print(
            "mofeas label: error: --ray needs Ray, an optional dependency: pip install 'ray[default]'",
            file=sys.stderr,
        )
        return labelling.EXIT_ERROR

    binary = str(labelling.label_binary())
    out_dir = str(pathlib.Path(args.out).resolve())
    extra = forwarded(args)
    threads = _threads(args)
    # The driver holds --out's lock for the whole run (as mofeas-label does), and each task labels its own
    # shard without it.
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
        return labelling.EXIT_ERROR
    started_here = not ray.is_initialized()
    if started_here:
        if args.address:
            ray.init(address=args.address, log_to_driver=False)
        else:
            ray.init(num_cpus=args.num_cpus, include_dashboard=False, log_to_driver=False)

    @ray.remote(num_cpus=threads, max_retries=args.max_retries, retry_exceptions=True)
    def label_shard(shard: str) -> int:
        import subprocess

        command = [binary, shard, "--out", out_dir, *extra, "--quiet", "--no-out-lock"]
        result = subprocess.run(command, check=False, capture_output=True, text=True)
        if result.returncode == labelling.EXIT_CORRUPT_SHARD:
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

        shards = [str(pathlib.Path(s).resolve()) for s in args.shards]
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
                    code = labelling.EXIT_ERROR
                if code == labelling.EXIT_CORRUPT_SHARD:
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


def run(args: argparse.Namespace) -> int:
    if args.ray:
        return run_ray(args)
    command = [
        str(labelling.label_binary()),
        *map(str, args.shards),
        "--out",
        str(args.out),
        *forwarded(args),
    ]
    return labelling.run_command(command)
