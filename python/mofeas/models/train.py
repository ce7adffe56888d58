# SPDX-License-Identifier: Apache-2.0
"""Training library: BCE-with-logits, AdamW + cosine decay, seeded, checkpoint/resume, CSV logs.

The decision threshold is tuned on a held-out validation split (whole scenes) by maximising balanced accuracy,
then frozen into the saved model file together with the model config and a hash of the training data.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import math
import pathlib
import random
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from mofeas.models import build_model, build_preprocessor, make_config
from mofeas.models.augment import RandomYaw
from mofeas.models.common import count_parameters
from mofeas.models.dataset import (
    GraspDataset,
    Sample,
    collate_samples,
    grouped_batches,
    samples_hash,
    split_by_scene,
)
from mofeas.models.metrics import auroc, best_threshold, rates
from mofeas.models.preprocess.descriptors import DESCRIPTOR_VERSION
from mofeas.models.preprocess.module import Preprocessor

MODEL_FORMAT = "mofeas-graspfc"


@dataclasses.dataclass
class TrainSettings:
    """Knobs of one training run (CLI flags use the same names with dashes)."""

    family: str = "nnet"
    model: dict[str, Any] = dataclasses.field(default_factory=dict)  # overrides of the family config
    epochs: int = 40
    batch_size: int = 64
    lr: float = 1.5e-3
    weight_decay: float = 0.05
    warmup_steps: int = 0
    grad_clip: float = 1.0
    val_fraction: float = 0.1
    seed: int = 0
    yaw_augment: bool = False
    canonicalize: bool = False
    num_workers: int = 0
    device: str = "auto"
    out_dir: str = "out/train"
    resume: bool = True
    progress: bool = True
    max_steps_per_epoch: int = 0  # 0 = all
    stop_after_epochs: int = 0  # stop this invocation after N epochs (resume later); 0 = run to the end
    subset: str = ""  # description of the training subset (shown in evaluation tables)
    # Batches of few (scene, target) groups, so each scene is encoded once per batch, not once per sample.
    group_batches: bool = True
    # Keep the weights of the epoch with the best validation AUROC (early-stopping selection) instead of the
    # last epoch's. The threshold is then tuned on the same held-out scenes.
    keep_best: bool = False


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def autocast(device: torch.device):
    if device.type == "cuda":
        return torch.autocast(device_type="cuda", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


@torch.no_grad()
def predict(
    model: nn.Module, dataset: GraspDataset, batch_size: int, device: torch.device, progress: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Logits and labels of every sample of ``dataset`` (model in eval mode)."""
    model.eval()
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, collate_fn=collate_samples)
    logits, labels = [], []
    it = loader
    if progress:
        from tqdm import tqdm

        it = tqdm(loader, desc="predict", leave=False)
    for inputs, y in it:
        with autocast(device):
            out = model(to_device(inputs, device))
        logits.append(out.float().cpu())
        labels.append(y)
    if not logits:
        return np.zeros(0, np.float32), np.zeros(0, np.int64)
    return torch.cat(logits).numpy(), torch.cat(labels).numpy().astype(np.int64)


def save_model_file(path: pathlib.Path, payload: dict[str, Any]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def load_model_file(path: str | pathlib.Path, map_location: str = "cpu"):
    """A trained model file -> ``(model, preprocessor, metadata)``; the model is in eval mode."""
    from mofeas import (
        FileFormatError,  # a ValueError: a missing or malformed model file (exit 3, docs/cli.md)
    )

    path = pathlib.Path(path)
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:
        raise FileFormatError(f"{path}: not a readable mofeas model file ({exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != MODEL_FORMAT:
        raise FileFormatError(f"{path}: not a mofeas model file (expected format {MODEL_FORMAT!r})")
    if payload.get("descriptor_version") != DESCRIPTOR_VERSION:
        raise FileFormatError(
            f"{path}: descriptor version {payload.get('descriptor_version')} != "
            f"supported {DESCRIPTOR_VERSION}"
        )
    saved = dict(payload["model_config"])
    if "use_clearance" not in saved:
        # written before the clearance branch existed (or with a partial config): the weights tell
        saved["use_clearance"] = any(k.startswith("clearance.") for k in payload["state_dict"])
    if "clearance_rule" not in saved:  # written before the jaw rule: its stream mirrored the paper's ball
        saved["clearance_rule"] = "ball"
    cfg = make_config(payload["family"], saved)
    model = build_model(payload["family"], cfg)
    model.load_state_dict(payload["state_dict"])
    model.eval()
    pre = build_preprocessor(payload["family"], cfg, canonicalize=bool(payload["canonicalize"]))
    meta = {k: v for k, v in payload.items() if k not in ("state_dict",)}
    meta["model_config"] = dataclasses.asdict(cfg)  # the effective configuration, defaults filled in
    return model, pre, meta


def train(settings: TrainSettings, samples: Sequence[Sample]) -> dict[str, Any]:
    """Train one family on ``samples`` and write ``model.pt``, ``checkpoint.pt`` and ``log.csv`` to out_dir.

    Returns a summary dict (threshold, validation metrics, paths, parameter count).
    """
    out = pathlib.Path(settings.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    device = resolve_device(settings.device)
    seed_everything(settings.seed)
    cfg = make_config(settings.family, settings.model)
    model = build_model(settings.family, cfg).to(device)
    pre = build_preprocessor(settings.family, cfg, canonicalize=settings.canonicalize)
    train_s, val_s = split_by_scene(samples, settings.val_fraction, settings.seed)
    if not train_s:
        raise ValueError("no training samples")
    pos_rate = float(np.mean([s.label for s in train_s]))
    if pos_rate in (0.0, 1.0):
        raise ValueError(
            f"training set has a single class (positive rate {pos_rate}); cannot train a classifier"
        )
    pos_weight = (1.0 - pos_rate) / pos_rate
    transform = RandomYaw() if settings.yaw_augment else None
    ds_train = GraspDataset(train_s, pre, transform=transform, seed=settings.seed)
    ds_val = GraspDataset(val_s, pre, seed=settings.seed)
    ds_train_eval = GraspDataset(train_s, pre, seed=settings.seed)
    steps_per_epoch = math.ceil(len(train_s) / settings.batch_size)
    if settings.max_steps_per_epoch:
        steps_per_epoch = min(steps_per_epoch, settings.max_steps_per_epoch)
    total_steps = max(1, steps_per_epoch * settings.epochs)
    opt = torch.optim.AdamW(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)

    def lr_lambda(step: int) -> float:
        if step < settings.warmup_steps:
            return (step + 1) / settings.warmup_steps
        progress = (step - settings.warmup_steps) / max(1, total_steps - settings.warmup_steps)
        return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda)
    loss_fn = nn.BCEWithLogitsLoss(pos_weight=torch.tensor(pos_weight, device=device))
    data_hash = samples_hash(train_s)
    ckpt_path = out / "checkpoint.pt"
    log_path = out / "log.csv"
    start_epoch = 0
    best: dict[str, Any] = {"auroc": -1.0, "epoch": 0, "state": None}  # for keep_best
    if settings.resume and ckpt_path.exists():
        ckpt = torch.load(ckpt_path, map_location=device, weights_only=True)
        if ckpt.get("data_hash") != data_hash or ckpt.get("family") != settings.family:
            raise ValueError(
                f"{ckpt_path}: checkpoint is for different data or family; use a new --out or --no-resume"
            )
        config_now = json.dumps(dataclasses.asdict(cfg), sort_keys=True, default=list)
        saved_config = ckpt.get("model_config")
        if saved_config is not None:
            same = saved_config == config_now
        else:  # written before checkpoints recorded their config: compare the weights' names and shapes
            # (a difference that changes no weight shape, e.g. crop_radius, goes unnoticed there)
            want = {k: tuple(v.shape) for k, v in model.state_dict().items()}
            same = want == {k: tuple(v.shape) for k, v in ckpt["model"].items()}
        if not same:
            raise ValueError(
                f"{ckpt_path}: checkpoint is for another {settings.family} configuration (now {config_now}); "
                "use a new --out or --no-resume"
            )
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        start_epoch = int(ckpt["epoch"])
        best = ckpt.get("best", best)
    elif log_path.exists():
        log_path.unlink()
    fields = [
        "epoch",
        "steps",
        "lr",
        "train_loss",
        "train_acc",
        "val_loss",
        "val_auroc",
        "val_bacc",
        "seconds",
    ]
    new_log = not log_path.exists()
    log_file = open(log_path, "a", newline="")
    writer = csv.DictWriter(log_file, fieldnames=fields)
    if new_log:
        writer.writeheader()
    try:
        end_epoch = settings.epochs
        if settings.stop_after_epochs:
            end_epoch = min(end_epoch, start_epoch + settings.stop_after_epochs)
        for epoch in range(start_epoch, end_epoch):
            t0 = time.perf_counter()
            torch.manual_seed(settings.seed * 1000003 + epoch)  # order shuffles, dropout: resumable
            ds_train.epoch = epoch
            gen = torch.Generator().manual_seed(settings.seed * 7919 + epoch)
            if settings.group_batches:
                batches = grouped_batches(ds_train, settings.batch_size, gen)
            else:  # the order a shuffled DataLoader would draw
                order = torch.randperm(len(ds_train), generator=gen).tolist()
                batches = [
                    order[i : i + settings.batch_size] for i in range(0, len(order), settings.batch_size)
                ]
            loader = DataLoader(
                ds_train, batch_sampler=batches, collate_fn=collate_samples, num_workers=settings.num_workers
            )
            model.train()
            it = loader
            bar = None
            if settings.progress:
                from tqdm import tqdm

                bar = tqdm(
                    loader,
                    desc=f"{settings.family} epoch {epoch + 1}/{settings.epochs}",
                    leave=False,
                    total=steps_per_epoch,
                )
                it = bar
            tot_loss = 0.0
            tot_correct = 0
            tot_n = 0
            steps = 0
            for inputs, y in it:
                if steps >= steps_per_epoch:
                    break
                inputs = to_device(inputs, device)
                y = y.to(device)
                with autocast(device):
                    logits = model(inputs)
                loss = loss_fn(logits.float(), y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                if settings.grad_clip > 0:
                    nn.utils.clip_grad_norm_(model.parameters(), settings.grad_clip)
                opt.step()
                sched.step()
                steps += 1
                tot_loss += float(loss.detach()) * y.numel()
                tot_correct += int(((logits.float() >= 0) == (y > 0.5)).sum())
                tot_n += y.numel()
                if bar is not None:
                    bar.set_postfix(loss=f"{tot_loss / tot_n:.4f}")
            row = {
                "epoch": epoch + 1,
                "steps": steps,
                "lr": f"{sched.get_last_lr()[0]:.6g}",
                "train_loss": f"{tot_loss / max(1, tot_n):.6f}",
                "train_acc": f"{tot_correct / max(1, tot_n):.6f}",
                "val_loss": "",
                "val_auroc": "",
                "val_bacc": "",
            }
            if len(ds_val):
                vl, vy = predict(model, ds_val, settings.batch_size, device)
                val_loss = loss_fn(torch.from_numpy(vl).to(device), torch.from_numpy(vy).float().to(device))
                row["val_loss"] = f"{float(val_loss):.6f}"
                val_auroc = auroc(vy, vl)
                row["val_auroc"] = f"{val_auroc:.6f}"
                if settings.keep_best and val_auroc > best["auroc"]:
                    best = {
                        "auroc": val_auroc,
                        "epoch": epoch + 1,
                        "state": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
                    }
                row["val_bacc"] = f"{rates(vy, vl, best_threshold(vy, vl))['balanced_accuracy']:.6f}"
            row["seconds"] = f"{time.perf_counter() - t0:.2f}"
            writer.writerow(row)
            log_file.flush()
            torch.save(
                {
                    "model": model.state_dict(),
                    "optimizer": opt.state_dict(),
                    "scheduler": sched.state_dict(),
                    "epoch": epoch + 1,
                    "data_hash": data_hash,
                    "family": settings.family,
                    "model_config": json.dumps(dataclasses.asdict(cfg), sort_keys=True, default=list),
                    "best": best,
                },
                ckpt_path,
            )
    finally:
        log_file.close()
    selected_epoch = end_epoch
    if settings.keep_best and best["state"] is not None:
        model.load_state_dict(best["state"])
        selected_epoch = int(best["epoch"])
    # Threshold: tuned on validation (held-out scenes); training data only if there is no validation split.
    if len(ds_val):
        vl, vy = predict(model, ds_val, settings.batch_size, device)
        threshold_source = "validation"
    else:
        vl, vy = predict(model, ds_train_eval, settings.batch_size, device)
        threshold_source = "training (no validation split)"
    threshold = best_threshold(vy, vl)
    val_metrics = {"auroc": auroc(vy, vl), **rates(vy, vl, threshold), "n": int(vy.size)}
    payload = {
        "format": MODEL_FORMAT,
        "family": settings.family,
        "model_config": dataclasses.asdict(cfg),
        "descriptor_version": DESCRIPTOR_VERSION,
        "canonicalize": settings.canonicalize,
        "yaw_augment": settings.yaw_augment,
        "threshold": float(threshold),
        "threshold_source": threshold_source,
        "train_positive_rate": pos_rate,
        "pos_weight": pos_weight,
        "data_hash": data_hash,
        "selected_epoch": selected_epoch,
        "num_train": len(train_s),
        "num_val": len(val_s),
        "parameters": count_parameters(model),
        "settings": json.loads(json.dumps(dataclasses.asdict(settings), default=str)),
        "val_metrics": val_metrics,
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
    }
    save_model_file(out / "model.pt", payload)
    summary = {k: v for k, v in payload.items() if k != "state_dict"}
    summary["model_path"] = str(out / "model.pt")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary


def preprocessor_of(model_meta: dict[str, Any]) -> Preprocessor:
    cfg = make_config(model_meta["family"], model_meta["model_config"])
    return build_preprocessor(model_meta["family"], cfg, canonicalize=bool(model_meta["canonicalize"]))
