# SPDX-License-Identifier: Apache-2.0
"""``mofeas export``: TorchScript with preprocessing, validation and metadata inside."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", help="trained model file (model.pt from `mofeas train`)")
    parser.add_argument("--out", required=True, help="TorchScript file to write (e.g. graspfc_nnet.ts)")
    parser.add_argument(
        "--check-shard",
        default=None,
        help="shard whose scenes are used to check scripted == eager (two scenes, varying N and B)",
    )
    parser.add_argument(
        "--atol", type=float, default=1e-5, help="largest scripted-vs-eager logit difference accepted"
    )


def check_inputs_from_shard(shard: str, scenes: int = 2):
    import torch

    from mofeas import io
    from mofeas.models.dataset import grasp_segmentation, load_scene

    inputs = []
    with_grasps = (sc for sc in (load_scene(shard, key) for key in io.shard_keys(shard)) if len(sc.grasps))
    for i, sc in zip(range(scenes), with_grasps):
        obj = int(sc.grasps[0, 16])
        same = sc.grasps[sc.grasps[:, 16] == obj]
        b = max(1, min(same.shape[0], 3 + 5 * i))
        inputs.append((sc.points, grasp_segmentation(sc.object_ids, obj), same[:b]))
    if len(inputs) == 1:  # still vary N and B: drop every other point, take one grasp
        p, s, g = inputs[0]
        keep = torch.arange(p.shape[0]) % 2 == 0
        keep |= s == 1
        inputs.append((p[keep], s[keep], g[:1]))
    return inputs


def run(args: argparse.Namespace) -> int:
    from mofeas.models.export import export_model

    checks = check_inputs_from_shard(args.check_shard) if args.check_shard else None
    meta = export_model(args.model, args.out, check_inputs=checks, atol=args.atol)
    extra = f", scripted vs eager max |diff| {meta['max_abs_diff']:.2e}" if "max_abs_diff" in meta else ""
    print(
        f"exported {meta['family']} (threshold {meta['threshold']:.4f}, canonicalization "
        f"{meta['canonicalization']}) to {args.out}{extra}"
    )
    return 0
