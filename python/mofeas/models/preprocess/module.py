# SPDX-License-Identifier: Apache-2.0
"""The torch module that composes the preprocessing: :class:`Preprocessor` (raw inputs of one scene and its
grasps -> the tensors a family needs; :func:`mofeas.models.build_preprocessor` configures it per family) and
:func:`collate` (per-scene outputs -> a batch).
"""

from __future__ import annotations

import torch
from torch import Tensor

from mofeas.models.preprocess.clearance import (
    clearance_cells,
    encode_clearance,
    gripper_gaps_cells,
    gripper_geometry,
    jaw_parameters,
)
from mofeas.models.preprocess.descriptors import (
    farthest_point_sample,
    occupancy_grid,
    pose_descriptor,
    swept_volume_grid,
    swept_volume_points,
)
from mofeas.models.preprocess.frames import (
    local_crop,
    one_hot_segmentation,
    rotate_scene,
    rotated_crop,
    target_centroid,
    yaw_rotation,
)
from mofeas.models.preprocess.validate import validate_grasps, validate_scene

# Keys whose leading dimension is the scene (S), not the grasp (B).
SCENE_KEYS = ("centroid", "cloud_xyz", "cloud_feat", "grid", "grid_center")


class Preprocessor(torch.nn.Module):
    """Raw inputs of one scene and ``B`` grasps -> the tensors a family needs (TorchScript module).

    Scene-level outputs have a leading dimension 1; grasp-level outputs a leading dimension ``B``.
    Keys: ``pose [B,17]`` always; ``cloud_xyz [1,M,3]``, ``cloud_feat [1,M,3]`` (one-hot) when
    ``num_points > 0``; ``crop_feat [B,k,6]``, ``crop_mask [B,k]`` when ``crop_points > 0``; ``grid
    [1,4,D,D,D]`` and ``grid_center [1,3]`` when ``grid_size > 0``; ``rot_crop [B,4,s,s,s]`` when
    ``rot_crop_size > 0``; ``swept_grid [B,1,D,D,D]`` / ``swept_points [B,M]`` when ``swept``; ``clearance [B,20]`` when
    ``clearance`` (:func:`gripper_clearance`, with the labeller's voxel size, epsilon and standoff); ``centroid
    [1,3]`` always.
    """

    def __init__(
        self,
        num_points: int = 0,
        crop_points: int = 0,
        crop_radius: float = 0.12,
        grid_size: int = 0,
        grid_resolution: float = 0.01,
        rot_crop_size: int = 0,
        rot_crop_extent: float = 0.08,
        swept: bool = False,
        canonicalize: bool = False,
        clearance: bool = False,
        clearance_points: int = 128,
        clearance_pregrasp_points: int = 64,
        clearance_resolution: float = 0.01,
        clearance_epsilon: float = 0.03,
        clearance_standoff: float = 0.10,
        clearance_rule: str = "ball",
    ) -> None:
        super().__init__()
        if clearance_rule not in ("ball", "jaw"):
            raise ValueError(f"clearance_rule {clearance_rule!r}: must be 'jaw' or 'ball'")
        self.clearance_rule = clearance_rule
        #: the jaw region's constants ([] for the ball rule), from the C++ labeller's own geometry
        self.clearance_jaw: list[float] = jaw_parameters() if clearance_rule == "jaw" else []
        self.clearance = clearance
        self.clearance_points = clearance_points
        self.clearance_pregrasp_points = clearance_pregrasp_points
        # the gripper's solids, from the C++ collision checker (preprocess.clearance.gripper_geometry)
        gripper = (
            gripper_geometry()
            if clearance
            else [torch.zeros(0, 3), torch.zeros(0), torch.zeros(0, 3), torch.zeros(0, 8), torch.zeros(2)]
        )
        self.register_buffer("hull_normals", gripper[0], persistent=False)
        self.register_buffer("hull_offsets", gripper[1], persistent=False)
        self.register_buffer("hull_vertices", gripper[2], persistent=False)
        self.register_buffer("finger_boxes", gripper[3], persistent=False)
        self.register_buffer("gripper_dims", gripper[4], persistent=False)
        self.clearance_resolution = clearance_resolution
        self.clearance_epsilon = clearance_epsilon
        self.clearance_standoff = clearance_standoff
        self.num_points = num_points
        self.crop_points = crop_points
        self.crop_radius = crop_radius
        self.grid_size = grid_size
        self.grid_resolution = grid_resolution
        self.rot_crop_size = rot_crop_size
        self.rot_crop_extent = rot_crop_extent
        self.swept = swept
        self.canonicalize = canonicalize

    def forward(
        self, points: Tensor, segmentation: Tensor, grasps: Tensor, fps_index: Tensor | None = None
    ) -> dict[str, Tensor]:
        return self.encode_grasps(self.encode_scene(points, segmentation, fps_index), grasps)

    @torch.jit.export
    def encode_scene(
        self, points: Tensor, segmentation: Tensor, fps_index: Tensor | None = None
    ) -> dict[str, Tensor]:
        """The grasp-independent half: validated cloud, FPS, canonicalisation, scene-level keys.

        Besides the scene keys of :data:`SCENE_KEYS` it holds ``points`` / ``segmentation`` (canonicalised)
        and ``rotation [3, 3]`` (the canonicalising yaw, identity without it) for :meth:`encode_grasps`.
        """
        validate_scene(points, segmentation)
        points = points.float()
        segmentation = segmentation.long()
        # FPS runs on the points as given, before canonicalisation, so a cached index (training) and the
        # exported module pick the same points; FPS is rotation invariant up to float rounding anyway.
        idx = torch.zeros(0, dtype=torch.long, device=points.device)
        if self.num_points > 0:
            if fps_index is None:
                idx = farthest_point_sample(points, self.num_points)
            else:
                if fps_index.dim() != 1 or fps_index.shape[0] != self.num_points:
                    raise ValueError("mofeas: fps_index must have shape [" + str(self.num_points) + "]")
                if bool((fps_index < 0).any()) or bool((fps_index >= points.shape[0]).any()):
                    raise ValueError("mofeas: fps_index out of range for " + str(points.shape[0]) + " points")
                idx = fps_index
        rot = torch.eye(3, dtype=points.dtype, device=points.device)
        if self.canonicalize:
            c = target_centroid(points, segmentation)
            rot = yaw_rotation(-torch.atan2(c[1], c[0])).to(points.dtype)
            points = points @ rot.t()
        centroid = target_centroid(points, segmentation)
        out: dict[str, Tensor] = {}
        out["points"] = points
        out["segmentation"] = segmentation
        out["rotation"] = rot
        out["centroid"] = centroid.unsqueeze(0)
        if self.num_points > 0:
            out["cloud_xyz"] = points[idx].unsqueeze(0)
            out["cloud_feat"] = one_hot_segmentation(segmentation[idx]).unsqueeze(0)
        if self.clearance:
            cells = clearance_cells(points, segmentation, rot, self.clearance_resolution)
            out["clearance_cells"] = cells[0]
            out["clearance_seg"] = cells[1]
            out["clearance_points"] = cells[2]
            out["clearance_index"] = cells[3]
            out["clearance_table_z"] = cells[4]
        if self.grid_size > 0:
            out["grid"] = occupancy_grid(
                points, segmentation, centroid, self.grid_size, self.grid_resolution
            ).unsqueeze(0)
            out["grid_center"] = centroid.unsqueeze(0)
        return out

    @torch.jit.export
    def encode_grasps(self, scene: dict[str, Tensor], grasps: Tensor) -> dict[str, Tensor]:
        """The per-grasp half over a :meth:`encode_scene` result; returns the family's full batch.

        ``scene`` is not modified, so one encoding can serve many grasp batches (the C++ cascade).
        """
        validate_grasps(grasps)
        grasps = grasps.float()
        points = scene["points"]
        segmentation = scene["segmentation"]
        if self.canonicalize:
            grasps = rotate_scene(points[:0], grasps, scene["rotation"])[1]
        centroid = scene["centroid"][0]
        out: dict[str, Tensor] = {}
        for key in ["centroid", "cloud_xyz", "cloud_feat", "grid", "grid_center"]:  # SCENE_KEYS
            if key in scene:
                out[key] = scene[key]
        out["pose"] = pose_descriptor(grasps, centroid)
        if self.num_points > 0 and self.swept:
            out["swept_points"] = swept_volume_points(scene["cloud_xyz"][0], grasps)
        if self.clearance:
            cells = [
                scene["clearance_cells"],
                scene["clearance_seg"],
                scene["clearance_points"],
                scene["clearance_index"],
                scene["clearance_table_z"],
            ]
            gripper = [
                self.hull_normals,
                self.hull_offsets,
                self.hull_vertices,
                self.finger_boxes,
                self.gripper_dims,
            ]
            gaps = gripper_gaps_cells(
                cells,
                grasps,
                scene["rotation"],
                gripper,
                self.clearance_resolution,
                self.clearance_points,
                self.clearance_pregrasp_points,
                self.clearance_epsilon,
                self.clearance_standoff,
                self.clearance_jaw if len(self.clearance_jaw) > 0 else None,
            )
            out["clearance"] = encode_clearance(gaps)
        if self.crop_points > 0:
            crop = local_crop(points, segmentation, grasps, self.crop_points, self.crop_radius)
            out["crop_feat"] = crop[0]
            out["crop_mask"] = crop[1]
        if self.grid_size > 0 and self.swept:
            out["swept_grid"] = swept_volume_grid(grasps, centroid, self.grid_size, self.grid_resolution)
        if self.rot_crop_size > 0:
            out["rot_crop"] = rotated_crop(
                points, segmentation, grasps, self.rot_crop_size, self.rot_crop_extent
            )
        return out


def collate(items: list[dict[str, Tensor]]) -> dict[str, Tensor]:
    """Concatenate per-sample preprocessor outputs into a batch with a ``scene_index [B]`` entry.

    Each item is the output of :class:`Preprocessor` for one scene (S = 1) and its grasps.
    """
    out: dict[str, Tensor] = {}
    keys = list(items[0].keys())
    for key in keys:
        out[key] = torch.cat([it[key] for it in items], dim=0)
    scene_index: list[Tensor] = []
    for i, it in enumerate(items):
        scene_index.append(torch.full((it["pose"].shape[0],), i, dtype=torch.long))
    out["scene_index"] = torch.cat(scene_index)
    return out
