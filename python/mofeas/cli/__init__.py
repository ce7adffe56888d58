# SPDX-License-Identifier: Apache-2.0
"""The ``mofeas`` command line (the ``mofeas`` script and ``python -m mofeas.cli``). Each subcommand is a module
of this package (``mofeas.cli.synth``, ``mofeas.cli.label``, ...) holding its argument parsing and the call into
the library, and is imported lazily, so ``mofeas --help`` stays fast and a command's heavy dependencies load
only when it runs. This module holds the dispatch and the one error and exit-code scheme (docs/cli.md)."""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, help). Each module defines `add_arguments(parser)` and `run(args) -> int`.
COMMANDS: dict[str, tuple[str, str]] = {
    "synth": ("mofeas.cli.synth", "generate a synthetic GraspNet-style benchmark as HDF5 shards"),
    "graspnet": ("mofeas.cli.graspnet", "build shards from a GraspNet-1Billion dataset folder"),
    "subset": ("mofeas.cli.subset", "make 5K-Bal / natural-rate training subsets from labelled shards"),
    "show": ("mofeas.cli.show", "render a shard scene (cloud, foreground, grasp close-up, top view)"),
    "stats": ("mofeas.cli.stats", "per-split statistics table for shards and labels"),
    "label": ("mofeas.cli.label", "label shards with the C++ labeller, locally or on Ray"),
    "audit": ("mofeas.cli.audit", "audit label files: deciding causes, spurious target blocks, budget noise"),
    "train": ("mofeas.cli.train", "train a GraspFC feasibility classifier (nnet, conv3d, ptx)"),
    "eval": (
        "mofeas.cli.eval",
        "evaluate trained classifiers: Table 1, OOD, rotation, robustness, ROC",
    ),
    "export": ("mofeas.cli.export", "export a trained classifier to TorchScript for the C++ cascade"),
    "eval-cascade": (
        "mofeas.cli.eval_cascade",
        "cascade tables (latency, pre-filtering, ranking) with the labeller as planner",
    ),
}


#: What each command's ``--out`` names: a folder it writes into, or a file it writes. main() checks that it
#: can write there before the command starts, so a read-only or missing location fails at once, by name.
OUTPUTS: dict[str, str] = {
    "synth": "dir", "graspnet": "dir", "subset": "file", "show": "file", "audit": "dir", "train": "dir",
    "eval": "dir", "export": "file", "eval-cascade": "dir",
}  # fmt: skip

#: Exit codes of every mofeas command (docs/cli.md): the labeller's scheme.
EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_BAD_FILE = 0, 1, 2, 3


# ``--out`` cannot be written (read-only, not a folder, no space): raised before any work.
from mofeas.errors import OutputError  # noqa: E402


def check_writable(path: str, kind: str) -> None:
    """Checks that ``path`` (a folder, or a file's folder) can take a file: creates the missing folders,
    writes and removes a probe file, then removes the folders it created (the command makes them when it
    writes, so a command refused later leaves nothing behind).

    Raises:
        OutputError: naming the path and the operating system's reason.
    """
    import os
    import pathlib

    target = pathlib.Path(path)
    folder = target if kind == "dir" else (target.parent if str(target.parent) else pathlib.Path("."))
    if kind == "file" and target.is_dir():
        raise OutputError(f"--out {path}: is a folder, expected a file name")
    created = [p for p in [folder, *folder.parents] if not p.exists()]
    probe = folder / f".mofeas-write-probe-{os.getpid()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with open(probe, "wb") as f:
            f.write(b"x")
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        raise OutputError(f"cannot write to --out {path}: {e.strerror or e}") from None
    finally:
        for p in [probe, *created]:  # deepest first
            try:
                p.rmdir() if p.is_dir() else p.unlink()
            except OSError:
                pass


def exit_code(exc: BaseException) -> int:
    """The scheme's code for a known failure: 3 a malformed or missing input file, 2 a value outside its
    range (or another invalid argument), 1 the file system or the machine."""
    from mofeas import FileFormatError

    if isinstance(exc, (FileFormatError, FileNotFoundError)):
        return EXIT_BAD_FILE
    if isinstance(exc, ValueError):
        return EXIT_USAGE
    return EXIT_ERROR


def report_error(command: str, exc: BaseException) -> int:
    """Prints ``mofeas COMMAND: error: ...`` (one line, no traceback) and returns :func:`exit_code`."""
    print(f"mofeas {command}: error: {exc}", file=sys.stderr)
    return exit_code(exc)


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to every option's help unless the help already names its default: a flag's
    False reads 'off', a --no-X flag's True and a None or empty default read 'not given' (the help says what
    that means). Required options and positional arguments show none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" in text.lower()
            or default is argparse.SUPPRESS
            or not action.option_strings
            or action.required
        ):
            return text
        if isinstance(action, argparse._StoreFalseAction):  # a --no-X flag: its True means "not given"
            return f"{text} (default: not given)"
        if default is False:
            return f"{text} (default: off)"
        if default is None or (isinstance(default, list) and not default):
            return f"{text} (default: not given)"
        return f"{text} (default: %(default)s)"


def parse(argv: list[str]) -> argparse.Namespace:
    """Parses a mofeas command line exactly as :func:`main` does, without running it (the docs tests check
    every documented command with it). Raises SystemExit on a bad command line, as argparse does."""
    from mofeas import __version__

    parser = argparse.ArgumentParser(
        prog="mofeas", description="motion-feasibility benchmark and classifiers"
    )
    parser.add_argument("--version", action="version", version=f"mofeas {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name, (module_name, help_text) in COMMANDS.items():
        command_parser = sub.add_parser(
            name, help=help_text, description=help_text, formatter_class=DefaultsHelpFormatter
        )
        if name == chosen:
            module = importlib.import_module(module_name)
            module.add_arguments(command_parser)
            command_parser.set_defaults(_run=module.run)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(sys.argv[1:] if argv is None else list(argv))
    return run_command(args.command, args)


def run_command(name: str, args: argparse.Namespace) -> int:
    """Runs a parsed command with the one error scheme: an unwritable ``--out`` is refused before any work;
    a known failure prints one line ``mofeas NAME: error: ...`` (no traceback; ``MOFEAS_DEBUG=1`` re-raises)
    and exits 1 (the file system, the machine), 2 (a value out of range) or 3 (a malformed input file)."""
    import os

    from mofeas import FileFormatError, InvalidInputError, MofeasError

    try:
        if name in OUTPUTS and getattr(args, "out", None):
            check_writable(args.out, OUTPUTS[name])
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print(f"mofeas {name}: interrupted", file=sys.stderr)
        return 128 + 2
    except (FileFormatError, InvalidInputError, MofeasError, OSError) as e:
        if os.environ.get("MOFEAS_DEBUG"):
            raise
        return report_error(name, e)
    except ModuleNotFoundError as e:  # a dependency missing from this environment: exit 1, one line
        if os.environ.get("MOFEAS_DEBUG") or not e.name or e.name.split(".")[0] == "mofeas":
            raise
        package = e.name.split(".")[0]
        print(
            f"mofeas {name}: error: needs the Python package {package!r}, which this environment cannot import "
            f"({e}); install it (pip install {package}) or reinstall mofeas with its dependencies",
            file=sys.stderr,
        )
        return 1
