# SPDX-License-Identifier: Apache-2.0
"""TorchScript export: round trip on real inputs of varying N and B, metadata, refusal of foreign files,
input validation inside the exported module, the narrow jit-deprecation filter, and the CLI chain."""

from __future__ import annotations

import json
import pathlib
import warnings

import pytest
import torch
from mofeas.models.dataset import grasp_segmentation, load_samples, load_scene
from mofeas.models.export import INPUT_SPEC, export_model, load_exported, quiet_jit
from mofeas.models.train import TrainSettings, load_model_file, train
from test_models import SMALL
from toys.data import write_toy_shard


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    shard = write_toy_shard(root / "train.h5", scenes=3, seed=11)
    return root, shard


@pytest.fixture(scope="module", params=["nnet", "conv3d", "ptx"])
def exported(request, data):
    root, shard = data
    family = request.param
    samples = load_samples([shard])
    out = root / family
    train(
        TrainSettings(
            family=family,
            model=SMALL[family],
            epochs=2,
            batch_size=16,
            val_fraction=0.34,
            out_dir=str(out),
            progress=False,
            canonicalize=(family == "ptx"),
        ),
        samples,
    )
    return family, out / "model.pt"


def real_inputs(shard, key: str, b: int, keep_every: int = 1):
    sc = load_scene(str(shard), key)
    obj = int(sc.grasps[0, 16])
    seg = grasp_segmentation(sc.object_ids, obj)
    keep = (torch.arange(sc.points.shape[0]) % keep_every == 0) | (seg == 1)
    grasps = sc.grasps[sc.grasps[:, 16] == obj][:b]
    return sc.points[keep], seg[keep], grasps


@pytest.mark.slow
def test_round_trip_matches_eager_for_other_n_and_b(exported, data, tmp_path):
    family, model_file = exported
    _, shard = data
    checks = [real_inputs(shard, "000000", 3)]
    meta = export_model(model_file, tmp_path / "m.ts", check_inputs=checks)
    module, loaded = load_exported(tmp_path / "m.ts")
    assert loaded == json.loads(json.dumps(meta)) or loaded["family"] == family
    for key in (
        "family",
        "input_spec",
        "descriptor_version",
        "threshold",
        "canonicalization",
        "training_data_hash",
    ):
        assert key in loaded
    assert loaded["family"] == family and loaded["input_spec"] == json.loads(json.dumps(INPUT_SPEC))
    assert loaded["canonicalization"] == ("target_azimuth" if family == "ptx" else "none")
    model, pre, train_meta = load_model_file(model_file)
    assert loaded["threshold"] == pytest.approx(train_meta["threshold"])
    assert loaded["training_data_hash"] == train_meta["data_hash"]
    from mofeas.models.export import ExportedGraspFC

    eager = ExportedGraspFC(pre, model, train_meta["threshold"]).eval()
    with torch.no_grad():
        for key, b, every in [("000001", 1, 2), ("000002", 7, 1), ("000001", 5, 3)]:
            p, s, g = real_inputs(shard, key, b, every)
            out = module(p, s, g)
            assert out.shape == (g.shape[0],) and out.dtype == torch.float32
            torch.testing.assert_close(out, eager(p, s, g), atol=1e-5, rtol=0)
            assert torch.equal(module.predict(p, s, g), out >= loaded["threshold"])


@pytest.mark.parametrize(
    "mutate,message",
    [
        (lambda p, s, g: (p.clone().index_fill_(0, torch.tensor([3]), float("nan")), s, g), "NaN"),
        (lambda p, s, g: (p[:0], s[:0], g), "empty"),
        (lambda p, s, g: (p, s, g[:, :16]), r"\[B, 17\]"),
        (lambda p, s, g: (p, s, g[:0]), "grasps is empty"),
        (lambda p, s, g: (p[:, :2], s, g), r"\[N, 3\]"),
        (lambda p, s, g: (p, s[:-1], g), "segmentation must have shape"),
        (lambda p, s, g: (p, s * 0 + 3, g), "segmentation values"),
        (lambda p, s, g: (p, torch.where(s == 1, 2, s), g), "no target points"),
        (lambda p, s, g: (p, s.float(), g), "integer tensor"),
        (lambda p, s, g: (p, s, g.clone().index_fill_(1, torch.tensor([4]), 3.0)), "not a rotation"),
    ],
)
def test_bad_inputs_fail_clearly_in_eager_and_exported(exported, data, tmp_path_factory, mutate, message):
    family, model_file = exported
    _, shard = data
    path = tmp_path_factory.getbasetemp() / f"bad_{family}.ts"
    if not path.exists():
        export_model(model_file, path)
    module, _ = load_exported(path)
    model, pre, meta = load_model_file(model_file)
    p, s, g = mutate(*real_inputs(shard, "000000", 2))
    with pytest.raises(torch.jit.Error, match=message):
        module(p, s, g)
    with pytest.raises(ValueError, match=message):
        pre(p, s, g)


def test_loading_foreign_files_fails_clearly(tmp_path, exported):
    _, model_file = exported
    junk = tmp_path / "junk.ts"
    junk.write_bytes(b"definitely not a zip archive")
    with pytest.raises(ValueError, match="not a mofeas exported model"):
        load_exported(junk)

    class Plain(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return x * 2

    plain = tmp_path / "plain.ts"
    with quiet_jit():
        torch.jit.save(torch.jit.script(Plain()), str(plain))
    with pytest.raises(ValueError, match="without mofeas.json metadata"):
        load_exported(plain)
    with pytest.raises(FileNotFoundError):
        load_exported(tmp_path / "missing.ts")
    with pytest.raises(ValueError, match="not a (readable )?mofeas model file"):
        load_model_file(plain)


def test_mismatched_spec_or_version_fails_clearly(tmp_path, exported):
    _, model_file = exported
    path = tmp_path / "m.ts"
    export_model(model_file, path)
    other = json.loads(json.dumps(INPUT_SPEC))
    other["inputs"][2]["shape"] = ["B", 16]
    with pytest.raises(ValueError, match="input spec mismatch"):
        load_exported(path, expected_spec=other)
    # Rewrite the metadata with another descriptor version.
    with quiet_jit():
        extra = {"mofeas.json": ""}
        module = torch.jit.load(str(path), _extra_files=extra)
        meta = json.loads(extra["mofeas.json"])
        meta["descriptor_version"] = 99
        torch.jit.save(module, str(tmp_path / "v99.ts"), _extra_files={"mofeas.json": json.dumps(meta)})
    with pytest.raises(ValueError, match="descriptor version 99"):
        load_exported(tmp_path / "v99.ts")


def test_jit_deprecation_filter_is_narrow():
    class M(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return x + 1

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with quiet_jit():
            torch.jit.script(M())
            warnings.warn("`torch.foo` is deprecated", DeprecationWarning, stacklevel=1)
    assert [str(w.message) for w in seen] == ["`torch.foo` is deprecated"]
    # pyproject's filter (pytest -W error) lets the bare jit call through: it matches torch 2.13's text.
    torch.jit.script(M())


def test_cli_train_export_eval_chain(tmp_path, data):
    from mofeas.cli import main

    _, shard = data
    test_shard = write_toy_shard(tmp_path / "novel.h5", scenes=2, seed=12, split="novel")
    ood = write_toy_shard(tmp_path / "cl.h5", scenes=2, seed=13, split="cluttered")
    sets = [f"--set={k}={json.dumps(v)}" for k, v in SMALL["nnet"].items()]
    assert (
        main(
            [
                "train",
                str(shard),
                "--family",
                "nnet",
                "--balanced",
                "24",
                "--epochs",
                "2",
                "--batch-size",
                "8",
                "--out",
                str(tmp_path / "t"),
                "--no-progress",
                *sets,
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "export",
                str(tmp_path / "t" / "model.pt"),
                "--out",
                str(tmp_path / "m.ts"),
                "--check-shard",
                str(test_shard),
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "eval",
                "--models",
                str(tmp_path / "t" / "model.pt"),
                "--shards",
                str(test_shard),
                str(ood),
                "--seeds",
                "2",
                "--yaws",
                "0,90",
                "--out",
                str(tmp_path / "e"),
            ]
        )
        == 0
    )
    results = json.loads((tmp_path / "e" / "results.json").read_text())[0]
    assert set(results["splits"]) == {"novel", "cluttered"}
    assert (
        len(results["splits"]["cluttered"]["seeds"]) == 2
        and "mean" in results["splits"]["cluttered"]["auroc"]
    )
    assert set(results["rotation"]["auroc"]) == {"0", "90"}
    assert set(results["robustness"]["auroc"]) == {"jitter_5mm", "jitter_10mm", "dropout_20", "dropout_50"}
    table = (tmp_path / "e" / "table1.md").read_text()
    # the default NNet: all three scene branches and the clearance stream, named from the model's config
    assert "| GraspFC-NNet | PointNeXt-S | Pose + Crop + Cloud + clearance | 24-Bal |" in table
    assert (tmp_path / "e" / "roc.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "e" / "reliability.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    novel = results["splits"]["novel"]
    assert 0.0 <= novel["ece"] <= 1.0 and 0.0 <= novel["brier_prior"] <= 1.0
    assert sum(b["count"] for b in novel["reliability"]) == novel["n"]
    assert "mean" in results["splits"]["cluttered"]["ece"]  # averaged over the OOD seeds
    assert "| GraspFC-NNet | novel |" in table


def _patch_largest_tensor(path: pathlib.Path, out: pathlib.Path) -> None:
    """A copy of an exported archive with 8 bytes changed in place inside its largest tensor record (the
    archive's CRC is left stale, as a bit flip on disk would leave it)."""
    import zipfile

    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = max((i for i in z.infolist() if "/data/" in i.filename), key=lambda i: i.file_size)
    name_len, extra_len = (
        int.from_bytes(raw[info.header_offset + 26 : info.header_offset + 28], "little"),
        int.from_bytes(raw[info.header_offset + 28 : info.header_offset + 30], "little"),
    )
    start = info.header_offset + 30 + name_len + extra_len + info.file_size // 2
    for k in range(8):
        raw[start + k] ^= 0x5A
    out.write_bytes(bytes(raw))


def test_changed_weights_are_refused_naming_the_file_and_tensor(tmp_path, exported):
    import mofeas

    family, model_file = exported
    path = tmp_path / "m.ts"
    meta = export_model(model_file, path)
    assert len(meta["tensor_sha256"]) >= 4 and all(len(d) == 64 for d in meta["tensor_sha256"].values())
    load_exported(path)  # the untouched file loads
    bad = tmp_path / "patched.ts"
    _patch_largest_tensor(path, bad)
    with pytest.raises(
        mofeas.FileFormatError, match=r"patched\.ts: tensor '.+' does not match its recorded digest"
    ):
        load_exported(bad)
    if hasattr(mofeas, "Cascade") and getattr(mofeas._core, "Cascade", None) is not None:
        mofeas.Cascade(str(path), expected_family=family)  # the C++ loader accepts the untouched file
        with pytest.raises(mofeas.FileFormatError, match="does not match its recorded digest"):
            mofeas.Cascade(str(bad))
    # a file without digests (exported before they existed, or stripped) is refused with what to do
    with quiet_jit():
        extra = {"mofeas.json": ""}
        module = torch.jit.load(str(path), _extra_files=extra)
        stripped = json.loads(extra["mofeas.json"])
        del stripped["tensor_sha256"]
        torch.jit.save(module, str(tmp_path / "old.ts"), _extra_files={"mofeas.json": json.dumps(stripped)})
    with pytest.raises(mofeas.FileFormatError, match="no tensor digests.*re-export"):
        load_exported(tmp_path / "old.ts")


@pytest.mark.parametrize(
    "raw,message",
    [
        (b"\xff\xfe not utf-8 \x80", "not UTF-8|not valid JSON"),
        (b"[1, 2]", "not a JSON object"),
        (b"{oops", "not valid JSON"),
    ],
)
def test_undecodable_metadata_is_a_file_format_error_naming_the_file(tmp_path, exported, raw, message):
    import zipfile

    import mofeas

    _, model_file = exported
    path = tmp_path / "m.ts"
    export_model(model_file, path)
    bad = tmp_path / "bad_meta.ts"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(bad, "w", zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            data = raw if info.filename.endswith("extra/mofeas.json") else src.read(info.filename)
            dst.writestr(info, data)
    with pytest.raises(mofeas.FileFormatError, match=rf"bad_meta\.ts: .*({message})"):
        load_exported(bad)
