# SPDX-License-Identifier: Apache-2.0
"""The two command lines behave like one tool (issue 16, part): ``--version`` on both, one version everywhere
(the package metadata from pyproject.toml, ``mofeas.__version__`` and CMake's project version compiled into
mofeas-label must agree, so a release cannot bump one and not the others), and every option's help text with
its default shown."""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import re
import subprocess
import sys

import mofeas
import pytest
from mofeas import labelling
from mofeas.cli import COMMANDS, DefaultsHelpFormatter


def test_one_version_on_both_command_lines():
    wanted = importlib.metadata.version("mofeas")
    assert mofeas.__version__ == wanted
    py = subprocess.run(
        [sys.executable, "-m", "mofeas.cli", "--version"], capture_output=True, text=True, check=False
    )
    assert py.returncode == 0, py.stderr
    assert py.stdout.strip() == f"mofeas {wanted}"
    cpp = subprocess.run(
        [str(labelling.label_binary()), "--version"], capture_output=True, text=True, check=False
    )
    assert cpp.returncode == 0, cpp.stderr
    assert cpp.stdout.strip().split(" (Panda assets: ")[0] == f"mofeas-label {wanted}"


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_mofeas_option_has_help_with_its_default(command):
    parser = argparse.ArgumentParser(prog=f"mofeas {command}", formatter_class=DefaultsHelpFormatter)
    importlib.import_module(COMMANDS[command][0]).add_arguments(parser)
    text = parser.format_help()
    for action in parser._actions:
        if (
            isinstance(action, (argparse._HelpAction, argparse._VersionAction))
            or action.help == argparse.SUPPRESS
        ):
            continue  # a hidden alias (an old spelling) is not listed
        name = action.option_strings[0] if action.option_strings else action.dest
        assert action.help, f"mofeas {command} {name}: no help text"
        if action.option_strings and not action.required:  # every option, flags and unset ones included
            helpline = parser._get_formatter()._get_help_string(action)
            assert "default" in helpline.lower(), (
                f"mofeas {command} {name}: default {action.default!r} not shown"
            )
    assert "--help" in text


def test_every_mofeas_label_option_has_help_and_shows_its_default():
    res = subprocess.run(
        [str(labelling.label_binary()), "--help"], capture_output=True, text=True, check=False
    )
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    options = [i for i, line in enumerate(lines) if re.match(r"^  (-\w,)?--[\w-]+", line)]
    assert len(options) > 20
    for i in options:
        line = lines[i]
        name = re.match(r"^  (?:-\w,)?(--[\w-]+)", line).group(1)
        words = line.split()
        has_text = len(re.split(r"\s{2,}", line.strip())) > 1 or (
            i + 1 < len(lines) and lines[i + 1].startswith(" " * 20)
        )
        assert has_text, f"mofeas-label {name}: no help text"
        takes_value = len(words) > 1 and re.match(r"^(TEXT|INT|FLOAT|UINT)", words[1])
        if name in ("--help", "--version") or "REQUIRED" in line:
            continue
        block = " ".join([line, *[x for x in lines[i + 1 : i + 4] if x.startswith(" " * 20)]])
        spec = re.split(r"\s{2,}", line.strip())[0]  # e.g. "--k INT:INT in [0 - 1000000]=1"
        if takes_value:
            assert "=" in spec or "(default:" in block, (
                f"mofeas-label {name}: default not shown ({line.strip()})"
            )
        else:  # a flag
            assert "(default: off)" in block, (
                f"mofeas-label {name}: flag's default not shown ({line.strip()})"
            )


def _mofeas(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "mofeas.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_an_unwritable_out_is_refused_before_any_work(tmp_path):
    """Every writing command checks --out first: /proc/sys takes no file, even for root."""
    for command in (
        ["synth", "--split", "seen", "--scenes", "1", "--preset", "small", "--no-progress"],
        ["eval-cascade", "--models", str(tmp_path / "none.ts"), "--shards", str(tmp_path / "none.h5")],
    ):
        r = _mofeas(*command, "--out", "/proc/sys/mofeas")
        assert r.returncode == 1, r.stderr
        assert f"mofeas {command[0]}: error: cannot write to --out /proc/sys/mofeas" in r.stderr
        assert "Traceback" not in r.stderr


def test_the_probe_leaves_no_folder_behind_when_the_command_refuses(tmp_path):
    out = tmp_path / "new" / "deeper"
    r = _mofeas("synth", "--split", "nope", "--out", out)
    assert r.returncode == 2 and "mofeas synth: error:" in r.stderr, r.stderr
    assert not (tmp_path / "new").exists()


def test_a_malformed_input_file_exits_3_naming_it(tmp_path):
    bad = tmp_path / "scene_0000.h5"
    bad.write_text("not a shard")
    r = _mofeas("stats", bad)
    assert r.returncode == 3, r.stderr
    assert f"mofeas stats: error: {bad}: not an HDF5 file" in r.stderr and "Traceback" not in r.stderr


def test_mofeas_label_offers_every_labeller_option_with_its_default(capsys):
    """`mofeas label` reads mofeas-label's option table (one home) and offers each option, showing its default."""
    from mofeas import cli
    from mofeas.cli import label

    options = [o for o in label.offered_options() if not o["hidden"]]  # hidden aliases are not listed
    assert {"--threads", "--seed", "--max-iterations", "--scene-resolution-m", "--wait", "--cascade"} <= {
        o["name"] for o in options
    }
    with pytest.raises(SystemExit):
        cli.main(["label", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    text = text[text.index("labeller options") :]
    starts = [text.index(f"{o['name']} VALUE" if o["takes_value"] else f"{o['name']} ") for o in options]
    assert starts == sorted(starts)  # listed in the labeller's order
    for o, begin, end in zip(options, starts, [*starts[1:], len(text)]):
        if o["default"]:
            assert f"(default: {o['default']})" in text[begin:end], o["name"]
    threads = next(o for o in options if o["name"] == "--threads")
    assert threads["default"] == "2"  # the labeller's default, not a second one in Python


def test_mofeas_label_forwards_only_what_was_given():
    from mofeas.cli import label

    parser = argparse.ArgumentParser()
    label.add_arguments(parser)
    args = parser.parse_args(
        ["a.h5", "--out", "o", "--threads", "1", "--scene-resolution-m", "0.02", "--trajectories"]
    )
    assert label.forwarded(args) == [
        "--threads",
        "1",
        "--scene-resolution-m",
        "0.02",
        "--trajectories",
    ]
    assert label.forwarded(parser.parse_args(["a.h5", "--out", "o"])) == []


def test_ray_missing_is_one_line_not_a_traceback(monkeypatch, tmp_path, capsys):
    from mofeas import cli

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    assert cli.main(["label", str(tmp_path / "a.h5"), "--out", str(tmp_path / "o"), "--ray"]) == 1
    assert "--ray needs Ray" in capsys.readouterr().err


def test_a_missing_dependency_is_one_line_not_a_traceback(monkeypatch, tmp_path, capsys):
    """Any command whose dependency cannot be imported (here matplotlib, for `mofeas show`) exits 1 naming the
    package, without a traceback."""
    from mofeas import cli
    from toys.data import write_toy_shard

    shard = write_toy_shard(tmp_path / "toy.h5", scenes=1, seed=0)
    for module in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.setitem(sys.modules, module, None)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ModuleNotFoundError
    assert cli.main(["show", str(shard), "--out", str(tmp_path / "show.png")]) == 1
    err = capsys.readouterr().err
    assert "mofeas show: error: needs the Python package 'matplotlib'" in err and "Traceback" not in err, err


MISSING_INPUT = {  # each command pointed at a file or folder that does not exist
    "graspnet": ["--root", "{m}", "--split", "seen", "--scenes", "1", "--out", "{t}/o1"],
    "subset": ["{m}", "--out", "{t}/o2.h5"],
    "show": ["{m}/s.h5", "--out", "{t}/o3.png"],
    "stats": ["{m}"],
    "label": ["{m}/s.h5", "--out", "{t}/o4"],
    "audit": ["{m}/s.labels.h5", "--shards", "{m}", "--out", "{t}/o5"],
    "train": ["{m}", "--family", "nnet", "--out", "{t}/o6"],
    "eval": ["--models", "{m}/m.pt", "--shards", "{m}/s.h5", "--out", "{t}/o7"],
    "export": ["{m}/m.pt", "--out", "{t}/o8.ts"],
    "eval-cascade": ["--models", "{m}/m.ts", "--shards", "{m}/s.h5", "--out", "{t}/o9"],
}


@pytest.mark.slow
@pytest.mark.parametrize("command", sorted(MISSING_INPUT))
def test_every_command_names_a_missing_input_and_a_bad_flag(command, tmp_path):
    """Issue 16's bad-input walk: a missing input file exits 3 naming it, a bad flag exits 2 naming it, and
    neither shows a traceback (synth takes no input file: its bad flag only)."""
    missing = tmp_path / "missing"
    args = [a.format(m=missing, t=tmp_path) for a in MISSING_INPUT[command]]
    r = _mofeas(command, *args)
    assert r.returncode == 3, (r.returncode, r.stderr[-800:])
    assert str(missing) in r.stderr and "Traceback" not in r.stderr, r.stderr[-800:]
    bad = _mofeas(command, *args, "--no-such-flag")
    assert bad.returncode == 2 and "--no-such-flag" in bad.stderr and "Traceback" not in bad.stderr


def test_synth_names_a_bad_flag():
    bad = _mofeas("synth", "--no-such-flag")
    assert bad.returncode == 2 and "--no-such-flag" in bad.stderr


#: the settings field each renamed mofeas-label flag follows, and the flag's old spelling (a hidden alias)
RENAMED = {
    "--time-limit-s": ("planner.time_limit_s", "--time-limit"),
    "--range-rad": ("planner.range_rad", "--range"),
    "--motion-check-resolution-rad": ("planner.motion_check_resolution_rad", "--motion-resolution"),
    "--path-check-resolution-rad": ("planner.path_check_resolution_rad", "--path-resolution"),
    "--epsilon-m": ("epsilon_m", "--epsilon"),
    "--target-clearance-m": ("target_clearance_m", "--target-clearance"),
    "--scene-resolution-m": ("scene_resolution_m", "--resolution"),
    "--scene-distance-field-margin-m": ("scene_distance_field_margin_m", "--distance-field-margin"),
    "--pregrasp-standoff-m": ("pregrasp_standoff_m", "--standoff"),
    "--threshold": ("CascadeSettings.threshold", "--tau"),
}


def test_flags_follow_the_field_names_and_old_spellings_are_hidden_aliases(tmp_path):
    from mofeas.cli import label

    settings = labelling.default_settings()
    options = {o["name"]: o for o in labelling.labeller_options()}
    help_text = subprocess.run(
        [str(labelling.label_binary()), "--help"], capture_output=True, text=True
    ).stdout
    for new, (field, old) in RENAMED.items():
        assert new.lstrip("-").replace("-", "_") == field.split(".")[-1], new  # the flag is the field's name
        if not field.startswith("Cascade"):
            obj = settings
            for part in field.split("."):
                obj = getattr(obj, part)  # the field exists in LabelSettings
        assert not options[new]["hidden"] and options[old]["hidden"], (new, old)
        assert re.search(rf"^\s+{re.escape(new)}\b", help_text, re.M), new
        assert not re.search(rf"^\s+{re.escape(old)}(?![\w-])", help_text, re.M), old  # not listed
    # an old spelling sets the renamed option: the same label file, and a bad value names the new flag
    from toys.data import write_toy_shard

    shard = write_toy_shard(tmp_path / "alias.h5", scenes=1, seed=5, split="novel", grasps_per_object=3)
    outs = []
    for flag in ("--epsilon-m", "--epsilon"):
        out = tmp_path / flag.strip("-")
        cmd = [str(labelling.label_binary()), str(shard), "--out", str(out), "--threads", "1", "--quiet"]
        r = subprocess.run(cmd + ["--target-exclusion", "ball", flag, "0.05"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        outs.append((out / "alias.labels.h5").read_bytes())
    assert outs[0] == outs[1]
    r = subprocess.run(
        [str(labelling.label_binary()), str(shard), "--out", str(tmp_path / "bad"), "--epsilon", "5"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "--epsilon-m" in r.stderr, r.stderr
    # mofeas label takes the old spelling too and forwards it unchanged
    parser = argparse.ArgumentParser()
    label.add_arguments(parser)
    args = parser.parse_args(["a.h5", "--out", "o", "--epsilon", "0.05"])
    assert label.forwarded(args) == ["--epsilon", "0.05"]
