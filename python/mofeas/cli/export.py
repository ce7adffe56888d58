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


def run(args: argparse.Namespace) -> int:
    from mofeas.models.export import check_inputs_from_shard, export_model

    checks = check_inputs_from_shard(args.check_shard) if args.check_shard else None
    meta = export_model(args.model, args.out, check_inputs=checks, atol=args.atol)
    extra = f", scripted vs eager max |diff| {meta['max_abs_diff']:.2e}" if "max_abs_diff" in meta else ""
    print(
        f"exported {meta['family']} (threshold {meta['threshold']:.4f}, canonicalization "
        f"{meta['canonicalization']}) to {args.out}{extra}"
    )
    return 0
