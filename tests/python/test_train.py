# SPDX-License-Identifier: Apache-2.0
"""Training: shard reading, subsets, metrics, overfitting a tiny labelled set, determinism and resume."""

from __future__ import annotations

import csv
import json

import h5py
import numpy as np
import pytest
import torch
from mofeas.data import subsets
from mofeas.models import build_model, build_preprocessor, make_config
from mofeas.models.dataset import (
    GraspDataset,
    collate_samples,
    grasp_segmentation,
    grouped_batches,
    load_samples,
    load_scene,
    split_by_scene,
    table_to_base,
)
from mofeas.models.metrics import (
    auroc,
    best_threshold,
    calibration,
    prior_logit,
    rates,
    roc_curve,
    top_k_success,
)
from mofeas.models.train import TrainSettings, load_model_file, predict, train
from test_models import SMALL
from toys.data import random_rotation, write_toy_shard


def read_log(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def toy_shard(tmp_path_factory):
    return write_toy_shard(tmp_path_factory.mktemp("shards") / "train.h5", scenes=3, seed=0)


# ---------------------------------------------------------------------------------------------------- metrics


def test_auroc_matches_pairwise_definition():
    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, 200)
    s = np.round(rng.normal(size=200) + y, 1)  # rounding creates ties
    pos, neg = s[y == 1], s[y == 0]
    pairs = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    assert auroc(y, s) == pytest.approx(pairs / (len(pos) * len(neg)))
    fpr, tpr = roc_curve(y, s)
    assert np.trapezoid(tpr, fpr) == pytest.approx(auroc(y, s))


def test_best_threshold_maximises_balanced_accuracy_by_brute_force():
    rng = np.random.default_rng(1)
    y = rng.integers(0, 2, 150)
    s = rng.normal(size=150) + 1.5 * y
    t = best_threshold(y, s)
    brute = max(rates(y, s, c)["balanced_accuracy"] for c in np.r_[s, s.min() - 1, s.max() + 1])
    assert rates(y, s, t)["balanced_accuracy"] == pytest.approx(brute)


def test_top_k_success_per_scene():
    scenes = np.array([0, 0, 0, 1, 1, 1, 2, 2])
    labels = np.array([0, 0, 1, 1, 0, 0, 0, 0])  # scene 2 has no feasible grasp: excluded
    scores = np.array([0.9, 0.8, 0.1, 0.2, 0.9, 0.8, 0.5, 0.4])
    assert top_k_success(scenes, labels, scores, 1) == 0.0
    assert top_k_success(scenes, labels, scores, 3) == 1.0
    assert top_k_success(scenes, labels, scores, 2) == 0.0


# ---------------------------------------------------------------------------------------------------- data


def test_table_to_base_inverts_the_base_pose():
    rng = np.random.default_rng(2)
    t_tb = np.eye(4)
    t_tb[:3, :3] = random_rotation(rng)
    t_tb[:3, 3] = [0.3, -0.2, 0.1]
    pts = rng.normal(size=(10, 3)).astype(np.float32)
    g = np.zeros((2, 17), np.float32)
    for i in range(2):
        g[i, 4:13] = random_rotation(rng).reshape(-1)
        g[i, 13:16] = rng.normal(size=3)
    p_b, g_b = table_to_base(pts, g, t_tb)
    inv = np.linalg.inv(t_tb)
    np.testing.assert_allclose(p_b, (inv[:3, :3] @ pts.T).T + inv[:3, 3], atol=1e-5)
    for i in range(2):
        pose = np.eye(4)
        pose[:3, :3] = g[i, 4:13].reshape(3, 3)
        pose[:3, 3] = g[i, 13:16]
        expect = inv @ pose
        np.testing.assert_allclose(g_b[i, 4:13].reshape(3, 3), expect[:3, :3], atol=1e-5)
        np.testing.assert_allclose(g_b[i, 13:16], expect[:3, 3], atol=1e-5)


def test_shard_samples_and_per_grasp_segmentation(toy_shard):
    samples = load_samples([toy_shard])
    with h5py.File(toy_shard) as f, h5py.File(toy_shard.parent / "train.labels.h5") as fl:
        total = sum(f["scenes"][k]["grasps"].shape[0] for k in f["scenes"])
        positives = sum(int(fl["scenes"][k]["feasible"][()].sum()) for k in fl["scenes"])
        ids = f["scenes/000000/object_ids"][()]
    assert len(samples) == total and sum(s.label for s in samples) == positives
    sc = load_scene(str(toy_shard), "000000")
    oid = int(sc.grasps[0, 16])
    seg = grasp_segmentation(sc.object_ids, oid).numpy()
    np.testing.assert_array_equal(seg == 0, ids == -1)
    np.testing.assert_array_equal(seg == 1, ids == oid)
    np.testing.assert_array_equal(seg == 2, (ids >= 0) & (ids != oid))


def test_missing_labels_and_wrong_format_are_reported(tmp_path, toy_shard):
    lonely = write_toy_shard(tmp_path / "x.h5", scenes=1)
    (tmp_path / "x.labels.h5").unlink()
    with pytest.raises(FileNotFoundError, match="x.labels.h5"):
        load_samples([lonely])
    bad = tmp_path / "bad.h5"
    with h5py.File(bad, "w") as f:
        f.attrs["format"] = "something-else"
    write_toy_shard(tmp_path / "bad_src.h5", scenes=1)
    (tmp_path / "bad_src.labels.h5").rename(tmp_path / "bad.labels.h5")
    with pytest.raises(ValueError, match="bad.h5: attribute 'format': 'something-else'"):
        load_samples([bad])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_samples([tmp_path / "nowhere.h5"])


def test_invalid_input_grasps_are_never_samples(tmp_path):
    from mofeas import io

    shard = write_toy_shard(tmp_path / "t.h5", scenes=2, seed=4)
    lf = io.read_labels(io.label_file_path(shard))
    lf.scenes["000000"].failure_stage[:3] = subsets.INVALID_INPUT
    lf.scenes["000000"].feasible[:3] = 0
    io.write_labels(lf.path, shard, lf.scenes)
    samples = load_samples([shard])
    assert len(samples) == lf.num_labels - 3
    assert not {("000000", g) for g in range(3)} & {(s.scene, s.grasp) for s in samples}


def test_train_cli_subsets_and_the_recorded_rows(tmp_path, toy_shard, capsys):
    from mofeas.cli import main

    folder = toy_shard.parent
    quick = ["--family", "nnet", "--epochs", "1", "--batch-size", "8", "--val-fraction", "0", "--no-progress"]
    quick += [f"--set={k}={json.dumps(v)}" for k, v in SMALL["nnet"].items()]
    sub = tmp_path / "bal.h5"
    assert (
        main(["subset", str(folder), "--size", "16", "--min-score", "0.3", "--seed", "2", "--out", str(sub)])
        == 0
    )
    _, rows = subsets.read_subset(sub)
    assert main(["train", "--subset", str(sub), str(folder), "--out", str(tmp_path / "a"), *quick]) == 0
    attrs, used = subsets.read_subset(tmp_path / "a" / "train_subset.h5")
    assert attrs["kind"] == "balanced" and len(used) == 16 and used.feasible.sum() == 8
    for name in ("shard_index", "scene_key", "grasp_index", "feasible", "score"):
        np.testing.assert_array_equal(getattr(used, name), getattr(rows, name))
    assert used.shard_names == [str(toy_shard.resolve())]
    meta = load_model_file(tmp_path / "a" / "model.pt")[2]
    assert meta["settings"]["subset"] == "bal"
    # The record is itself a subset file that trains again (its shards named by absolute path).
    assert (
        main(
            [
                "train",
                "--subset",
                str(tmp_path / "a" / "train_subset.h5"),
                "--out",
                str(tmp_path / "b"),
                *quick,
            ]
        )
        == 0
    )
    # --balanced and --natural draw through mofeas.data.subsets, seeded.
    pool = subsets.collect_pool([toy_shard])
    for flags, kind, size in (
        (["--balanced", "12", "--min-score", "0.3"], "balanced", 12),
        (["--natural", "20"], "natural", 20),
    ):
        assert (
            main(["train", str(toy_shard), *flags, "--seed", "3", "--out", str(tmp_path / kind), *quick]) == 0
        )
        _, used = subsets.read_subset(tmp_path / kind / "train_subset.h5")
        expect = subsets.make_subset(pool, kind, size, 3, 0.3 if kind == "balanced" else 0.0)
        np.testing.assert_array_equal(used.grasp_index, expect.grasp_index)
        np.testing.assert_array_equal(used.scene_key, expect.scene_key)
    # A subset whose labels no longer match the label files is refused.
    lf_path = folder / "train.labels.h5"
    from mofeas import io

    lf = io.read_labels(lf_path)
    saved = lf_path.read_bytes()
    key, g = rows.scene_key[0].decode(), int(rows.grasp_index[0])
    lf.scenes[key].feasible[g] ^= 1
    lf.scenes[key].failure_stage[g] = 0 if lf.scenes[key].feasible[g] else 3
    io.write_labels(lf_path, toy_shard, lf.scenes)
    try:  # one line on stderr and the scheme's exit code (docs/cli.md), no traceback
        assert main(["train", "--subset", str(sub), str(folder), "--out", str(tmp_path / "c"), *quick]) in (
            2,
            3,
        )
        assert "relabelled" in capsys.readouterr().err
    finally:
        lf_path.write_bytes(saved)
    assert main(["train", "--subset", str(sub), "--out", str(tmp_path / "d"), *quick]) in (
        2,
        3,
    )  # looked up next to it
    assert "shard train.h5 not found" in capsys.readouterr().err


def test_split_by_scene_holds_out_whole_scenes(toy_shard):
    samples = load_samples([toy_shard])
    train_s, val_s = split_by_scene(samples, 0.34, seed=0)
    assert {s.scene for s in train_s}.isdisjoint({s.scene for s in val_s}) and val_s


@pytest.mark.parametrize("family", ["nnet", "conv3d", "ptx"])
def test_grouped_fetch_matches_one_sample_at_a_time(toy_shard, family):
    # A grouped batch encodes each (scene, target) once; its logits must equal scoring every sample alone,
    # in the requested order (evaluation relies on it for per-scene Top-k).
    torch.manual_seed(0)
    samples = load_samples([toy_shard])
    cfg = make_config(family, SMALL[family])
    model = build_model(family, cfg).eval()
    ds = GraspDataset(samples, build_preprocessor(family, cfg))
    order = torch.randperm(len(samples), generator=torch.Generator().manual_seed(3))[:40].tolist()
    inputs, labels = collate_samples(ds.__getitems__(order))
    assert inputs["centroid"].shape[0] < len(order)  # fewer scene rows than samples: groups were shared
    with torch.no_grad():
        grouped = model(inputs)
        single = torch.cat([model(collate_samples([ds[i]])[0]) for i in order])
    assert torch.equal(labels, torch.tensor([float(samples[i].label) for i in order]))
    torch.testing.assert_close(grouped, single, rtol=1e-4, atol=1e-4)


def test_grouped_batches_cover_every_sample_once_and_keep_groups_together(toy_shard):
    samples = load_samples([toy_shard])
    cfg = make_config("nnet", SMALL["nnet"])
    ds = GraspDataset(samples, build_preprocessor("nnet", cfg))
    batches = grouped_batches(ds, 16, torch.Generator().manual_seed(0))
    flat = [i for b in batches for i in b]
    assert sorted(flat) == list(range(len(samples))) and all(len(b) <= 16 for b in batches)
    keys = [ds.group_key(i) for i in flat]
    runs = sum(1 for a, b in zip(keys, keys[1:]) if a != b) + 1
    assert runs == len(set(keys))  # each group's samples are contiguous in the epoch order
    again = grouped_batches(ds, 16, torch.Generator().manual_seed(0))
    other = grouped_batches(ds, 16, torch.Generator().manual_seed(1))
    assert again == batches and other != batches


# ---------------------------------------------------------------------------------------------------- trainin


@pytest.mark.slow
@pytest.mark.parametrize("family", ["nnet", "conv3d", "ptx"])
def test_each_family_overfits_a_tiny_labelled_set(tmp_path, toy_shard, family):
    samples = load_samples([toy_shard])[:32]
    assert 0 < sum(s.label for s in samples) < len(samples)
    settings = TrainSettings(
        family=family,
        model=SMALL[family],
        epochs=25,
        batch_size=16,
        lr=3e-3,
        weight_decay=0.0,
        val_fraction=0.0,
        out_dir=str(tmp_path),
        progress=False,
    )
    summary = train(settings, samples)
    model, pre, meta = load_model_file(tmp_path / "model.pt")
    logits, labels = predict(model, GraspDataset(samples, pre), 32, torch.device("cpu"))
    acc = float(((logits >= 0) == (labels == 1)).mean())
    assert acc >= 0.99, (family, acc)
    assert meta["threshold_source"].startswith("training") and summary["pos_weight"] > 0
    rows = read_log(tmp_path / "log.csv")
    assert len(rows) == 25 and float(rows[-1]["train_loss"]) < float(rows[0]["train_loss"])


def test_resume_reproduces_an_uninterrupted_run(tmp_path, toy_shard):
    samples = load_samples([toy_shard])[:24]
    base = dict(family="nnet", model=SMALL["nnet"], batch_size=8, val_fraction=0.0, progress=False, seed=5)
    train(TrainSettings(epochs=4, out_dir=str(tmp_path / "a"), **base), samples)
    # Interrupted after 2 epochs (the schedule still spans 4), then resumed to 4.
    part = TrainSettings(epochs=4, out_dir=str(tmp_path / "b"), stop_after_epochs=2, **base)
    train(part, samples)
    assert len(read_log(tmp_path / "b" / "log.csv")) == 2
    part.stop_after_epochs = 0
    train(part, samples)
    a = torch.load(tmp_path / "a" / "model.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "b" / "model.pt", weights_only=True)["state_dict"]
    for k in a:
        torch.testing.assert_close(a[k], b[k], atol=0, rtol=0)
    assert len(read_log(tmp_path / "b" / "log.csv")) == 4


def test_keep_best_selects_the_best_validation_epoch_and_survives_resume(tmp_path, toy_shard):
    samples = load_samples([toy_shard])
    base = dict(
        family="nnet",
        model=SMALL["nnet"],
        batch_size=8,
        val_fraction=0.34,
        progress=False,
        seed=1,
        lr=3e-2,
        keep_best=True,
    )  # a high lr makes validation AUROC move between epochs
    part = TrainSettings(epochs=6, out_dir=str(tmp_path), stop_after_epochs=3, **base)
    train(part, samples)
    part.stop_after_epochs = 0
    summary = train(part, samples)
    log = [float(r["val_auroc"]) for r in read_log(tmp_path / "log.csv")]
    assert len(log) == 6
    assert summary["selected_epoch"] == int(np.argmax(log)) + 1
    # The saved model is that epoch's: its validation AUROC, recomputed, is the log's maximum.
    assert summary["val_metrics"]["auroc"] == pytest.approx(max(log), abs=1e-5)


def test_resume_refuses_a_checkpoint_for_other_data(tmp_path, toy_shard):
    samples = load_samples([toy_shard])
    s = TrainSettings(
        family="nnet",
        model=SMALL["nnet"],
        epochs=1,
        batch_size=16,
        val_fraction=0.0,
        out_dir=str(tmp_path),
        progress=False,
    )
    train(s, samples[:16])
    s.epochs = 2
    with pytest.raises(ValueError, match="different data"):
        train(s, samples[16:40])


def paper_nnet_settings(out_dir) -> TrainSettings:
    """One epoch of the small NNet without the clearance stream (the paper's architecture), no validation."""
    return TrainSettings(
        family="nnet",
        model=dict(SMALL["nnet"], use_clearance=False),
        epochs=1,
        batch_size=16,
        val_fraction=0.0,
        out_dir=str(out_dir),
        progress=False,
    )


@pytest.mark.parametrize("legacy", [False, True])
def test_resume_refuses_a_checkpoint_for_another_configuration(tmp_path, toy_shard, legacy):
    samples = load_samples([toy_shard])[:24]
    s = paper_nnet_settings(tmp_path)
    train(s, samples)
    if legacy:  # a checkpoint from before checkpoints recorded their config: the weights tell
        ckpt = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
        del ckpt["model_config"]
        torch.save(ckpt, tmp_path / "checkpoint.pt")
    s.epochs = 2
    s.model = dict(SMALL["nnet"])  # the clearance stream on
    with pytest.raises(ValueError, match="another nnet configuration.*--no-resume"):
        train(s, samples)
    s.model = dict(SMALL["nnet"], use_clearance=False)  # the same configuration resumes
    assert train(s, samples)["selected_epoch"] == 2


def test_single_class_training_set_is_rejected(tmp_path, toy_shard):
    neg = [s for s in load_samples([toy_shard]) if s.label == 0][:8]
    with pytest.raises(ValueError, match="single class"):
        train(
            TrainSettings(
                family="nnet",
                model=SMALL["nnet"],
                epochs=1,
                val_fraction=0.0,
                out_dir=str(tmp_path),
                progress=False,
            ),
            neg,
        )


@pytest.mark.slow
def test_learned_rule_transfers_to_held_out_scenes(tmp_path):
    # The toy label is a geometric rule (approach direction, distance to the base); a model trained on some
    # scenes must rank grasps of unseen scenes far better than chance.
    from mofeas.models.metrics import auroc

    train_s = load_samples([write_toy_shard(tmp_path / "a.h5", scenes=8, seed=21, grasps_per_object=12)])
    test_s = load_samples([write_toy_shard(tmp_path / "b.h5", scenes=3, seed=22, grasps_per_object=12)])
    settings = TrainSettings(
        family="conv3d",
        model=SMALL["conv3d"],
        epochs=10,
        batch_size=16,
        val_fraction=0.0,
        out_dir=str(tmp_path / "m"),
        progress=False,
    )
    train(settings, train_s)
    model, pre, _ = load_model_file(tmp_path / "m" / "model.pt")
    logits, labels = predict(model, GraspDataset(test_s, pre), 64, torch.device("cpu"))
    assert auroc(labels, logits) > 0.9


def test_a_model_file_from_before_the_clearance_stream_loads_without_it(tmp_path, toy_shard):
    from mofeas.models.train import load_model_file

    samples = load_samples([toy_shard])[:24]
    s = paper_nnet_settings(tmp_path)
    path = train(s, samples)["model_path"]
    payload = torch.load(path, weights_only=True)
    del payload["model_config"]["use_clearance"]  # the config such a file recorded
    del payload["model_config"]["clearance_width"]
    torch.save(payload, tmp_path / "old.pt")
    model, pre, meta = load_model_file(tmp_path / "old.pt")
    assert meta["model_config"]["use_clearance"] is False and not pre.clearance
    assert not any(k.startswith("clearance.") for k in model.state_dict())
    # a current file keeps its stream
    _, pre_now, meta_now = load_model_file(path)
    assert meta_now["model_config"]["use_clearance"] is False
    s2 = TrainSettings(**{**s.__dict__, "model": dict(SMALL["nnet"]), "out_dir": str(tmp_path / "new")})
    _, pre_new, meta_new = load_model_file(train(s2, samples)["model_path"])
    assert meta_new["model_config"]["use_clearance"] is True and pre_new.clearance


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def test_calibration_of_a_calibrated_model_and_of_a_shifted_one():
    """Labels drawn from sigmoid(logit): ECE ~ 0, Brier = E[p(1-p)], NLL = E[binary entropy] (derived from
    the logits, not from the implementation). Labels drawn from sigmoid(logit + 1): the ECE is the mean gap
    between the two probabilities (up to binning), and the shift of +1 removes it."""
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 2.0, 400_000)
    p = _sigmoid(z)
    y = rng.random(z.size) < p
    cal = calibration(y, z)
    assert cal["ece"] < 0.005
    np.testing.assert_allclose(cal["brier"], np.mean(p * (1 - p)), atol=2e-3)
    entropy = -(p * np.log(p) + (1 - p) * np.log1p(-p))
    np.testing.assert_allclose(cal["nll"], entropy.mean(), atol=3e-3)
    assert sum(b["count"] for b in cal["reliability"]) == z.size
    y_shift = rng.random(z.size) < _sigmoid(z + 1.0)
    off = calibration(y_shift, z)
    gap = np.mean(_sigmoid(z + 1.0) - p)  # every bin under-predicts; binning can only shrink |gap|
    assert 0.8 * gap < off["ece"] <= gap + 0.005
    assert calibration(y_shift, z, logit_shift=1.0)["ece"] < 0.005
    # a model whose logits are all +-30 stays finite and perfect on separable labels
    sep = calibration(np.array([1, 0, 1, 0]), np.array([30.0, -30.0, 30.0, -30.0]))
    assert sep["ece"] < 1e-9 and sep["brier"] < 1e-20 and np.isfinite(sep["nll"]) and sep["nll"] < 1e-12


def test_prior_logit_moves_a_balanced_prior_to_the_base_rate():
    """A score trained at a 50% prior, shifted by prior_logit(pi), has odds scaled by pi / (1 - pi)."""
    for pi in (0.1, 0.25, 0.5, 0.9):
        z = np.linspace(-4, 4, 9)
        q = _sigmoid(z + prior_logit(pi))
        np.testing.assert_allclose(q / (1 - q), np.exp(z) * pi / (1 - pi), rtol=1e-12)
    assert prior_logit(0.0) == 0.0 and prior_logit(1.0) == 0.0


def test_table1_names_the_branches_a_model_was_built_with():
    from mofeas.models.evaluate import encoder_and_inputs

    assert encoder_and_inputs("nnet", {}) == ("PointNeXt-S", "Pose + Crop + Cloud")
    assert encoder_and_inputs("nnet", {"use_local": False, "use_global": False, "use_clearance": True}) == (
        "MLP",
        "Pose + clearance",
    )
    assert encoder_and_inputs("nnet", {"use_global": False, "use_clearance": False}) == (
        "PointNet",
        "Pose + Crop",
    )
    assert encoder_and_inputs("ptx", {"use_clearance": True}) == ("PTv3", "Pose + Cloud + clearance")
    assert encoder_and_inputs("conv3d", None) == ("VGN + GIGA", "Pose + Voxel")
