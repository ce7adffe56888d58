# SPDX-License-Identifier: Apache-2.0
"""Rotation and jitter ablations scored against relabelled ground truth, not only the stored labels.

`mofeas eval` keeps each grasp's stored label when it rotates the scene about the base z axis or jitters the
cloud. That label is the labeller's verdict on the *unperturbed* cloud. The labeller voxelises the cloud on a
1 cm grid fixed in the robot base frame. A yaw that is not a multiple of 90 degrees, or a few millimetres of
jitter, moves points across voxel boundaries, so it changes the labeller's own verdict for grasps that graze
the scene. This tool applies the same perturbation and asks the labeller again. It then reports how many
labels change, and the model's AUROC against the stored and against the relabelled verdicts.

    python experiments/relabel_ablation.py --model runs/graspfc_nnet.ts --shards data/novel/*.h5 --labels labels \
        --yaw 0 30 90 --jitter-mm 5 --out out/relabel.json
"""

from __future__ import annotations

import argparse
import json
import pathlib
import zlib

import numpy as np


def yaw_matrix(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def rotate_rows(grasps: np.ndarray, rot: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """Grasp rows [G, 17] mapped by ``x -> rot x + shift`` (orientation and target point)."""
    g = grasps.astype(np.float64).copy()
    g[:, 4:13] = np.einsum("ij,njk->nik", rot, g[:, 4:13].reshape(-1, 3, 3)).reshape(-1, 9)
    g[:, 13:16] = g[:, 13:16] @ rot.T + shift
    return g


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, help="an exported model (.ts)")
    ap.add_argument("--shards", nargs="+", required=True)
    ap.add_argument("--labels", required=True, help="folder of the stored label files")
    ap.add_argument("--scenes-per-shard", type=int, default=2)
    ap.add_argument("--yaw", type=float, nargs="*", default=[0.0, 30.0, 90.0])
    ap.add_argument("--jitter-mm", type=float, nargs="*", default=[5.0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default="")
    args = ap.parse_args()

    import torch
    from mofeas import io
    from mofeas.labelling import default_settings, label
    from mofeas.models.dataset import grasp_segmentation, table_to_base
    from mofeas.models.export import quiet_jit
    from mofeas.models.metrics import auroc
    from tqdm import tqdm

    torch.set_num_threads(1)
    with quiet_jit():
        model = torch.jit.load(args.model, map_location="cpu")
    settings = [("yaw", y) for y in args.yaw] + [("jitter_mm", j) for j in args.jitter_mm]
    acc = {s: ([], [], []) for s in settings}  # stored label, relabelled, score
    work = [(sh, k) for sh in sorted(args.shards) for k in io.shard_keys(sh)[: args.scenes_per_shard]]
    for shard, key in tqdm(work, desc="scenes"):
        scene = io.read_scene(shard, key)
        label_file = io.read_labels(io.find_label_file(shard, args.labels))
        stored = label_file.scenes[key]
        # relabel exactly as the stored labels were made: same run seed, same settings (else planner randomness
        # or another configuration would count as "labels changed"; the yaw-0 row is the control)
        label_settings = default_settings()
        planner = label_settings.planner  # (a copy: set it back)
        planner.max_iterations = label_file.max_iterations
        label_settings.planner = planner
        if json.loads(label_settings.to_json()) != label_file.settings:
            raise SystemExit(
                f"{label_file.path}: labelled with other settings than the defaults; relabel those first"
            )
        keep = stored.failure_stage != io.labels.INVALID_INPUT_STAGE  # no verdict to compare
        t_tb = scene.robot_base_pose
        r_tb, p_tb = t_tb[:3, :3], t_tb[:3, 3]
        pts_b, grasps_b = table_to_base(scene.points, scene.grasps, t_tb)
        ids = torch.from_numpy(scene.object_ids.astype(np.int64))
        for kind, value in settings:
            pts = pts_b.astype(np.float64)
            grasps = grasps_b.astype(np.float64)
            if kind == "yaw":
                rot = yaw_matrix(value)
                pts = pts @ rot.T
                grasps = rotate_rows(grasps, rot, np.zeros(3))
            else:
                rng = np.random.default_rng(
                    [args.seed, zlib.crc32(f"{pathlib.Path(shard).name}/{key}".encode())]
                )
                pts = pts + rng.normal(0.0, value / 1000.0, pts.shape)
            # the labeller takes the table frame: x_table = R_tb x_base + p_tb
            out = label(
                pts @ r_tb.T + p_tb,
                scene.object_ids,
                rotate_rows(grasps, r_tb, p_tb),
                t_tb,
                table_plane=scene.table_plane,
                seed=label_file.seed,
                settings=label_settings,
                shard_name=pathlib.Path(shard).name,
                scene_key=key,
                threads=args.threads,
            )
            score = np.zeros(len(grasps))
            for oid in np.unique(grasps[:, 16]).astype(int):
                rows = np.where(grasps[:, 16] == oid)[0]
                with torch.no_grad():
                    score[rows] = model(
                        torch.from_numpy(pts).float(),
                        grasp_segmentation(ids, oid),
                        torch.from_numpy(grasps[rows]).float(),
                    ).numpy()
            acc[(kind, value)][0].extend(stored.feasible[keep].astype(int))
            acc[(kind, value)][1].extend(out.feasible[keep].astype(int))
            acc[(kind, value)][2].extend(score[keep])
    report = []
    for (kind, value), (old, new, score) in acc.items():
        old, new, score = map(np.asarray, (old, new, score))
        row = {
            "setting": kind,
            "value": value,
            "grasps": int(len(old)),
            "labels_changed": float((old != new).mean()),
            "auroc_stored_labels": float(auroc(old, score)),
            "auroc_relabelled": float(auroc(new, score)),
        }
        report.append(row)
        print(
            f"{kind} {value:g}: {row['grasps']} grasps, {100 * row['labels_changed']:.1f}% of labels change; "
            f"AUROC {row['auroc_stored_labels']:.3f} (stored labels) vs {row['auroc_relabelled']:.3f} (relabelled)"
        )
    if args.out:
        pathlib.Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.out).write_text(json.dumps({"settings": vars(args), "results": report}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
