# SPDX-License-Identifier: Apache-2.0
"""The ``mofeas`` command line. Each subcommand lives in its own module and is imported lazily, so
``mofeas --help`` stays fast and a command's heavy dependencies load only when it runs."""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, help). Each module defines `add_arguments(parser)` and `run(args) -> int`.
COMMANDS: dict[str, tuple[str, str]] = {
    "synth": ("mofeas.data.synth_cli", "generate a synthetic GraspNet-style benchmark as HDF5 shards"),
    "graspnet": ("mofeas.data.graspnet_cli", "build shards from a GraspNet-1Billion dataset folder"),
    "subset": ("mofeas.data.subset_cli", "make 5K-Bal / natural-rate training subsets from labelled shards"),
    "show": ("mofeas.data.show_cli", "render a shard scene (cloud, foreground, grasp close-up, top view)"),
    "stats": ("mofeas.data.stats_cli", "per-split statistics table for shards and labels"),
    "label": ("mofeas.labelling_cli", "label shards with the C++ labeller, locally or on Ray"),
    "audit": ("mofeas.audit_cli", "audit label files: deciding causes, spurious target blocks, budget noise"),
    "train": ("mofeas.models.train_cli", "train a GraspFC feasibility classifier (nnet, conv3d, ptx)"),
    "eval": ("mofeas.models.eval_cli", "evaluate trained classifiers: Table 1, OOD, rotation, robustness, ROC"),
    "export": ("mofeas.models.export_cli", "export a trained classifier to TorchScript for the C++ cascade"),
    "eval-cascade": ("mofeas.cascade_cli", "cascade tables (latency, pre-filtering, ranking) with the labeller as planner"),
}


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to an option's help unless the help already names its default, or the
    option has none worth showing (None, a flag's False, an empty list)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" in text.lower()
            or default is None
            or default is False
            or default is argparse.SUPPRESS
            or (isinstance(default, list) and not default)
            or not action.option_strings
        ):
            return text
        return f"{text} (default: %(default)s)"


def main(argv: list[str] | None = None) -> int:
    from mofeas import __version__

    parser = argparse.ArgumentParser(prog="mofeas", description="motion-feasibility benchmark and classifiers")
    parser.add_argument("--version", action="version", version=f"mofeas {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    argv = sys.argv[1:] if argv is None else argv
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name, (module_name, help_text) in COMMANDS.items():
        command_parser = sub.add_parser(
            name, help=help_text, description=help_text, formatter_class=DefaultsHelpFormatter
        )
        if name == chosen:
            module = importlib.import_module(module_name)
            module.add_arguments(command_parser)
            command_parser.set_defaults(_run=module.run)
    args = parser.parse_args(argv)
    return int(args._run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
