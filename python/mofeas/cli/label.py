# SPDX-License-Identifier: Apache-2.0
"""``mofeas label SHARDS --out DIR [mofeas-label options] [--ray [--address ADDR]]``.

Takes every ``mofeas-label`` option, with its defaults (read from the binary: one home), and passes the ones
given on to it. Local mode runs the C++ ``mofeas-label`` binary over all shards. ``--ray`` runs one Ray task per
shard, each calling the same binary on its shard, with retries (:func:`mofeas.labelling.label_on_ray`); per-grasp
seeds depend only on (seed, shard name, scene key, grasp index), so the label files equal a local run's byte for
byte.
"""

from __future__ import annotations

import argparse
import sys

from mofeas import labelling

#: Options of ``mofeas label`` itself; every other one is mofeas-label's.
OWN = {"--out", "--no-out-lock"}


def offered_options() -> list[dict]:
    """The mofeas-label options ``mofeas label`` offers and passes on: all of
    :func:`mofeas.labelling.labeller_options` but its own (:data:`OWN`)."""
    return [o for o in labelling.labeller_options() if o["name"] not in OWN]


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
        options = offered_options()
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


def run(args: argparse.Namespace) -> int:
    if args.ray:
        try:
            import ray  # noqa: F401
        except ImportError:
            print(
                "mofeas label: error: --ray needs Ray, an optional dependency: pip install 'ray[default]'",
                file=sys.stderr,
            )
            return labelling.EXIT_ERROR
        return labelling.label_on_ray(
            args.shards,
            args.out,
            forwarded(args),
            threads=_threads(args),
            max_retries=args.max_retries,
            address=args.address,
            num_cpus=args.num_cpus,
        )
    command = [
        str(labelling.label_binary()),
        *map(str, args.shards),
        "--out",
        str(args.out),
        *forwarded(args),
    ]
    return labelling.run_command(command)
