#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""`make demo`: the main job end to end on a small embedded synthetic benchmark.

1. the core: robot model (FK, IK) and collision queries against a tabletop cloud;
2. `mofeas synth`: small synthetic GraspNet-style train and novel splits (HDF5 shards);
3. `mofeas-label`: the four-stage RRT-Connect labeller (C++ binary);
4. `mofeas train`: GraspFC-NNet on a class-balanced subset;
5. `mofeas export`: TorchScript with metadata, checked against the eager model;
6. `mofeas eval`: the paper's Table 1 layout on the held-out novel split;
7. the C++ cascade: examples/embed_cascade built against an installed mofeas, then `mofeas eval-cascade`.

Every stage but training is resumable: a second `make demo` reuses the shards and labels the first one wrote
under out/demo/, and trains again, so the classifier is always the current code's (about 30 s).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import time

import mofeas
import mofeas.cascade
import mofeas.collision
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
BIN = pathlib.Path(sys.executable).parent


def banner(text: str) -> None:
    print(f"\n=== {text} " + "=" * max(0, 70 - len(text)), flush=True)


def run(*command: str | os.PathLike) -> None:
    """Runs a stage's command line as a user would, echoing it; fails the demo if it fails."""
    command = [str(c) for c in command]
    printable = " ".join(pathlib.Path(c).name if i == 0 else c for i, c in enumerate(command))
    print(f"$ {printable}", flush=True)
    start = time.perf_counter()
    subprocess.run(command, check=True)
    print(f"  ({time.perf_counter() - start:.1f} s)", flush=True)


def core_demo() -> None:
    banner("core: robot model, kinematics, collision")
    panda = mofeas.load_panda()
    print(
        f"robot: {panda.name}, {panda.dof} joints, TCP link {panda.tip_link}, max opening {panda.max_opening:.3f} m"
    )
    home_tcp = panda.tcp_pose(mofeas.HOME)
    print(
        f"FK  home TCP position {np.round(home_tcp[:3, 3], 4)}, approach axis {np.round(home_tcp[:3, 2], 3)}"
    )
    target = home_tcp.copy()
    target[:3, 3] += [0.2, 0.1, -0.25]
    start = time.perf_counter()
    ik = panda.ik(target, seed=0)
    print(
        f"IK  target {np.round(target[:3, 3], 3)}: {ik.status} in {ik.iterations} iterations, "
        f"{ik.attempts} attempt(s), error {ik.position_error_m * 1e3:.3f} mm / {ik.orientation_error_rad:.4f} rad, "
        f"{(time.perf_counter() - start) * 1e3:.2f} ms"
    )
    cloud, table_plane = mofeas.collision.tabletop_cloud(num_points=20000, seed=0)
    start = time.perf_counter()
    scene = mofeas.Scene.from_points(cloud, resolution_m=0.01, table_plane=table_plane)
    print(
        f"scene: tabletop cloud, {len(cloud)} points -> octree at 1 cm in {(time.perf_counter() - start) * 1e3:.1f} ms"
    )
    checker = mofeas.CollisionChecker(panda, scene)
    print(
        f"collision  home valid: {checker.is_valid(mofeas.HOME)}; IK solution valid: {checker.is_valid(ik.q)}"
    )
    low = mofeas.HOME.copy()
    low[1], low[3] = 1.3, -1.2  # shoulder forward, elbow open: the hand goes below the table top
    print(
        f"collision  arm lowered into the table valid: {checker.is_valid(low)}; contacts: {checker.contacts(low)[:4]}"
    )
    rng = np.random.default_rng(1)
    lower, upper = np.asarray(panda.lower_limits), np.asarray(panda.upper_limits)
    batch = lower + rng.random((20000, 7)) * (upper - lower)
    start = time.perf_counter()
    valid = checker.is_valid_batch(batch)
    seconds = time.perf_counter() - start
    print(
        f"collision  {len(batch)} random configurations: {valid.mean():.1%} valid, {len(batch) / seconds:,.0f} checks/s"
    )


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=pathlib.Path, default=ROOT / "out" / "demo")
    parser.add_argument("--train-scenes", type=int, default=6)
    parser.add_argument("--novel-scenes", type=int, default=3)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--fresh", action="store_true", help="delete --out first")
    args = parser.parse_args()
    if args.fresh and args.out.exists():
        shutil.rmtree(args.out)
    out: pathlib.Path = args.out
    mofeas_cli = BIN / "mofeas"
    started = time.perf_counter()

    core_demo()

    banner("benchmark: mofeas synth (small preset)")
    run(
        mofeas_cli,
        "synth",
        "--split",
        "train",
        "--preset",
        "small",
        "--scenes",
        args.train_scenes,
        "--seed",
        "0",
        "--out",
        out / "data",
        "--workers",
        args.threads,
        "--no-progress",
    )
    run(
        mofeas_cli,
        "synth",
        "--split",
        "novel",
        "--preset",
        "small",
        "--scenes",
        args.novel_scenes,
        "--seed",
        "1",
        "--out",
        out / "data",
        "--workers",
        args.threads,
        "--no-progress",
    )
    train_shards = sorted((out / "data" / "train").glob("*.h5"))
    novel_shards = sorted((out / "data" / "novel").glob("*.h5"))

    banner("labels: mofeas-label (IK, pre-grasp IK, RRT-Connect, approach)")
    for shards in (train_shards, novel_shards):
        run(
            BIN / "mofeas-label",
            *shards,
            "--out",
            out / "labels",
            "--threads",
            args.threads,
            "--seed",
            "0",
            "--max-iterations",
            "10000",
        )

    banner("classifier: mofeas train (GraspFC-NNet, class-balanced subset)")
    # The demo trains a lighter global branch (1,024 points) so it fits the 15-minute budget on 2 cores.
    run(
        mofeas_cli,
        "train",
        *train_shards,
        "--labels",
        out / "labels",
        "--family",
        "nnet",
        "--balanced",
        "600",
        "--epochs",
        args.epochs,
        "--batch-size",
        "32",
        "--set",
        "num_points=1024",
        "--set",
        "neighbors=16",
        "--seed",
        "0",
        "--out",
        out / "nnet",
        "--no-resume",
        "--no-progress",
    )  # always the current code

    banner("export: mofeas export (TorchScript + metadata)")
    run(
        mofeas_cli,
        "export",
        out / "nnet" / "model.pt",
        "--out",
        out / "graspfc_nnet.ts",
        "--check-shard",
        novel_shards[0],
    )

    banner("evaluation: mofeas eval on the novel split (Table 1 layout)")
    run(
        mofeas_cli,
        "eval",
        "--models",
        out / "nnet" / "model.pt",
        "--shards",
        *novel_shards,
        "--labels",
        out / "labels",
        "--out",
        out / "eval",
        "--no-rotation",
        "--no-robustness",
    )

    if mofeas.cascade.HAVE_CASCADE:
        banner("cascade: the C++ embedding example (find_package(mofeas)) on a held-out novel scene")
        build = ROOT / "build" / "wheel"
        prefix, example_build = out / "install", out / "embed_build"
        run("cmake", "--install", build, "--component", "dev", "--prefix", prefix)
        run(
            "cmake",
            "-S",
            ROOT / "examples" / "embed_cascade",
            "-B",
            example_build,
            "-G",
            "Ninja",
            "-DCMAKE_BUILD_TYPE=Release",
            f"-DCMAKE_PREFIX_PATH={prefix}",
        )
        run("cmake", "--build", example_build, "-j", args.threads)
        run(example_build / "embed_cascade", out / "graspfc_nnet.ts", novel_shards[0], "0", "rank", "1")

        banner("cascade tables: mofeas eval-cascade (Tables 2, 6, 7) on the novel split")
        run(
            mofeas_cli,
            "eval-cascade",
            "--models",
            out / "graspfc_nnet.ts",
            "--shards",
            *novel_shards,
            "--labels",
            out / "labels",
            "--out",
            out / "cascade",
            "--threads",
            args.threads,
            "--no-progress",
        )
    else:
        banner("cascade: not built (torch was not found at configure time)")

    print(f"\ndemo finished in {time.perf_counter() - started:.0f} s; outputs under {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
