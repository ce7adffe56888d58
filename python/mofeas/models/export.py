# SPDX-License-Identifier: Apache-2.0
"""TorchScript export of a trained GraspFC model, with its preprocessing and input validation inside.

The exported module maps raw inputs to logits::

    logits [B] = module(points [N, 3] float32, segmentation [N] int64, grasps [B, 17] float32)

in the robot base frame (see :mod:`mofeas.models.preprocess`). ``module.predict(...)`` applies the frozen
decision threshold. Metadata travels in ``_extra_files["mofeas.json"]``: family, input spec, descriptor
version, threshold, canonicalisation, training-data hash, model config.

torch 2.13 marks ``torch.jit`` deprecated; TorchScript stays because the C++ cascade loads it with
``torch::jit::load``. Only that DeprecationWarning is silenced, and only around our own jit calls.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import pathlib
import warnings
from typing import Any

import torch
from torch import Tensor, nn

from mofeas.errors import FileFormatError
from mofeas.models.preprocess.descriptors import DESCRIPTOR_VERSION, farthest_point_sample
from mofeas.models.preprocess.module import Preprocessor

EXPORT_FORMAT = "mofeas-graspfc-torchscript"
METADATA_FILE = "mofeas.json"

# The input/output contract of every exported model. A loader refuses files with a different spec.
INPUT_SPEC: dict[str, Any] = {
    "frame": "robot_base",
    "inputs": [
        {"name": "points", "shape": ["N", 3], "dtype": "float32", "units": "m"},
        {
            "name": "segmentation",
            "shape": ["N"],
            "dtype": "int64",
            "values": {"0": "table", "1": "target", "2": "distractor"},
        },
        {"name": "grasps", "shape": ["B", 17], "dtype": "float32", "layout": "graspnet17"},
    ],
    "outputs": [{"name": "logits", "shape": ["B"], "dtype": "float32"}],
}

_JIT_DEPRECATION = r"`torch\.jit\.\w+` is deprecated\. Please switch to `torch\."


@contextlib.contextmanager
def quiet_jit():
    """Silence exactly torch.jit's deprecation warning (torch 2.13) and nothing else."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_JIT_DEPRECATION, category=DeprecationWarning)
        yield


class ExportedGraspFC(nn.Module):
    """Preprocessing + classifier + frozen threshold as one scriptable module."""

    def __init__(self, preprocessor: Preprocessor, model: nn.Module, threshold: float) -> None:
        super().__init__()
        self.preprocessor = preprocessor
        self.model = model
        self.threshold = threshold

    def forward(self, points: Tensor, segmentation: Tensor, grasps: Tensor) -> Tensor:
        """The one-call path: logits ``[B]`` of ``grasps`` in one scene."""
        return self.score_encoded(self.encode_scene(points, segmentation), grasps)

    @torch.jit.export
    def encode_scene(self, points: Tensor, segmentation: Tensor) -> dict[str, Tensor]:
        """Everything about one scene and target that does not depend on the grasps (FPS, grids, the
        family's scene encoder). Score any number of grasp batches against it with :meth:`score_encoded`;
        the result equals :meth:`forward` on the same inputs."""
        return self.encode_scene_indexed(points, segmentation, self.sample_points(points))

    @torch.jit.export
    def sample_points(self, points: Tensor) -> Tensor:
        """The FPS indices ``encode_scene`` uses (empty for a family without a point cloud). They depend on
        the points only, not on the target, so one call can serve every target object of a scene."""
        if (
            self.preprocessor.num_points > 0
            and points.dim() == 2
            and points.shape[0] > 0
            and points.shape[1] == 3
        ):
            return farthest_point_sample(points.float(), self.preprocessor.num_points)
        return torch.zeros(0, dtype=torch.long, device=points.device)  # bad clouds: encode_scene* reports

    @torch.jit.export
    def encode_scene_indexed(
        self, points: Tensor, segmentation: Tensor, fps_index: Tensor
    ) -> dict[str, Tensor]:
        """:meth:`encode_scene` with the FPS indices of :meth:`sample_points` passed in (shared across the
        target objects of one scene by the C++ cascade); the preprocessor checks the index."""
        scene = self.preprocessor.encode_scene(
            points, segmentation, fps_index if self.preprocessor.num_points > 0 else None
        )
        cache = self.model.scene_cache(scene)
        out: dict[str, Tensor] = {}
        for key, value in scene.items():
            out[key] = value
        for key, value in cache.items():
            out[key] = value
        return out

    @torch.jit.export
    def score_encoded(self, scene: dict[str, Tensor], grasps: Tensor) -> Tensor:
        """Logits ``[B]`` of ``grasps`` against an :meth:`encode_scene` result (which is left unchanged)."""
        batch = self.preprocessor.encode_grasps(scene, grasps)
        batch["scene_index"] = torch.zeros(grasps.shape[0], dtype=torch.long, device=grasps.device)
        return self.model.forward_cached(batch, scene).float()

    @torch.jit.export
    def predict(self, points: Tensor, segmentation: Tensor, grasps: Tensor) -> Tensor:
        """Feasibility decisions ``[B]`` bool at the frozen threshold."""
        return self.forward(points, segmentation, grasps) >= self.threshold


def tensor_digests(module: torch.nn.Module) -> dict[str, str]:
    """SHA-256 of every parameter and buffer's contiguous CPU bytes, by name (the C++ cascade's
    ``verify_tensor_digests`` computes the same over ``named_parameters`` and ``named_buffers``)."""
    out: dict[str, str] = {}
    for name, t in list(module.named_parameters()) + list(module.named_buffers()):
        flat = t.detach().cpu().contiguous().reshape(-1)
        raw = flat.view(torch.uint8).numpy().tobytes() if flat.numel() else b""
        out[name] = hashlib.sha256(raw).hexdigest()
    return out


def verify_tensor_digests(module: torch.nn.Module, meta: dict[str, Any], path) -> None:
    """Refuses (``FileFormatError`` naming the file and tensor) a module whose weights are not the ones its
    metadata recorded at export."""
    recorded = meta.get("tensor_sha256")
    if not isinstance(recorded, dict):
        raise FileFormatError(
            f"{path}: metadata has no tensor digests ('tensor_sha256'); re-export the model with this mofeas"
        )
    got = tensor_digests(module)
    for name, digest in got.items():
        if name not in recorded:
            raise FileFormatError(
                f"{path}: tensor '{name}' has no recorded digest; the file was changed after export"
            )
        if recorded[name] != digest:
            raise FileFormatError(
                f"{path}: tensor '{name}' does not match its recorded digest: the weights changed after "
                "export (corrupted or edited file)"
            )
    if len(got) != len(recorded):
        raise FileFormatError(
            f"{path}: the metadata records {len(recorded)} tensor digests but the module holds {len(got)} "
            "tensors; the file was changed after export"
        )


def metadata_of(meta: dict[str, Any]) -> dict[str, Any]:
    import mofeas

    return {
        "format": EXPORT_FORMAT,
        "family": meta["family"],
        "input_spec": INPUT_SPEC,
        "descriptor_version": DESCRIPTOR_VERSION,
        "threshold": float(meta["threshold"]),
        "threshold_source": meta.get("threshold_source", ""),
        "canonicalization": "target_azimuth" if meta.get("canonicalize") else "none",
        "yaw_augment": bool(meta.get("yaw_augment", False)),
        "training_data_hash": meta.get("data_hash", ""),
        "model_config": meta.get("model_config", {}),
        "parameters": int(meta.get("parameters", 0)),
        "mofeas_version": mofeas.__version__,
        "torch_version": torch.__version__,
    }


def check_inputs_from_shard(
    shard: str | pathlib.Path, scenes: int = 2
) -> list[tuple[Tensor, Tensor, Tensor]]:
    """Inputs for :func:`export_model`'s scripted-vs-eager check from a shard: one target's grasps from each
    of the first ``scenes`` scenes with grasps (3, 8, ... of them), so N and B vary; with one such scene, a
    second input from it with every other non-target point dropped and one grasp."""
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


def export_model(
    model_file: str | pathlib.Path,
    out: str | pathlib.Path,
    check_inputs: list[tuple[Tensor, Tensor, Tensor]] | None = None,
    atol: float = 1e-5,
) -> dict[str, Any]:
    """Script a trained model file into ``out``; verify scripted == eager on ``check_inputs`` within atol.

    Returns the metadata dict (with ``max_abs_diff`` when checked).
    """
    from mofeas.models.train import load_model_file

    model, pre, meta = load_model_file(model_file)
    eager = ExportedGraspFC(pre, model, float(meta["threshold"])).eval()
    with quiet_jit():
        scripted = torch.jit.script(eager)
    metadata = metadata_of(meta)
    worst = 0.0
    with torch.no_grad():
        for points, seg, grasps in check_inputs or []:
            a = eager(points, seg, grasps)
            b = scripted(points, seg, grasps)
            diff = float((a - b).abs().max())
            worst = max(worst, diff)
            if not diff <= atol:
                raise RuntimeError(
                    f"scripted model differs from eager by {diff:.3g} > {atol} "
                    f"(N={points.shape[0]}, B={grasps.shape[0]})"
                )
    if check_inputs:
        metadata["max_abs_diff"] = worst
    return save_exported(scripted, out, metadata)


def save_exported(scripted, out: str | pathlib.Path, metadata: dict[str, Any]) -> dict[str, Any]:
    """Writes a scripted ``ExportedGraspFC`` with its metadata and the digests of its tensors (the one place
    exported files are written). Returns the metadata as written."""
    metadata = {**metadata, "tensor_sha256": tensor_digests(scripted)}
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with quiet_jit():
        torch.jit.save(scripted, str(out), _extra_files={METADATA_FILE: json.dumps(metadata, sort_keys=True)})
    return metadata


def load_exported(path: str | pathlib.Path, expected_spec: dict[str, Any] | None = None):
    """Load an exported model -> ``(module, metadata)``; ``mofeas.FileFormatError`` (a ValueError) naming the
    file for non-mofeas, undecodable, mismatched or altered files."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such exported model file")
    extra = {METADATA_FILE: ""}
    try:
        with quiet_jit():
            module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except UnicodeDecodeError as exc:  # torch decodes the extra file as UTF-8
        raise FileFormatError(f"{path}: {METADATA_FILE} metadata is not UTF-8 text ({exc.reason})") from exc
    except Exception as exc:
        raise FileFormatError(
            f"{path}: not a mofeas exported model (not a TorchScript archive: {str(exc).splitlines()[0]})"
        ) from exc
    raw = extra[METADATA_FILE]
    if not raw:
        raise FileFormatError(
            f"{path}: not a mofeas exported model (TorchScript file without {METADATA_FILE} metadata)"
        )
    try:
        meta = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{path}: {METADATA_FILE} metadata is not valid JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise FileFormatError(f"{path}: {METADATA_FILE} metadata is not a JSON object")
    if meta.get("format") != EXPORT_FORMAT:
        raise FileFormatError(
            f"{path}: metadata format is {meta.get('format')!r}, expected {EXPORT_FORMAT!r}"
        )
    if meta.get("descriptor_version") != DESCRIPTOR_VERSION:
        raise FileFormatError(
            f"{path}: descriptor version {meta.get('descriptor_version')} does not match this mofeas "
            f"({DESCRIPTOR_VERSION}); re-export the model"
        )
    spec = INPUT_SPEC if expected_spec is None else expected_spec
    if meta.get("input_spec") != json.loads(json.dumps(spec)):
        raise FileFormatError(
            f"{path}: input spec mismatch: file has {json.dumps(meta.get('input_spec'))}, "
            f"expected {json.dumps(spec)}"
        )
    verify_tensor_digests(module, meta, path)
    return module, meta
