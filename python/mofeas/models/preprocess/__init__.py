# SPDX-License-Identifier: Apache-2.0
"""The single preprocessing path shared by training and the exported TorchScript module.

Every function in this package is TorchScript-compatible and is compiled into the exported model, so the C++
cascade never re-implements preprocessing and training cannot drift from deployment.

Frame convention (descriptor version ``DESCRIPTOR_VERSION``):
    * ``points [N, 3]`` float32 and ``grasps [B, 17]`` float32 are both expressed in the **robot base frame**
      (``panda_link0``; z up, metres). Shards store the table frame; :mod:`mofeas.models.dataset` maps them
      with ``inv(robot_base_pose)``, which is what the cascade passes too.
    * ``segmentation [N]`` integer: ``0`` table, ``1`` target object (the object the grasps belong to),
      ``2`` distractor. All ``B`` grasps of one call share the same target object.
    * ``grasps`` use the GraspNet 17-float layout of ``docs/shard-format.md``
      ``[score, width, height, depth, R00..R22 (row-major), tx, ty, tz, object_id]`` with ``R`` mapping the
      grasp frame (x = approach, y = jaw closing) to the base frame and ``t`` the target point.

The modules, each building on the ones before it:
    * :mod:`~mofeas.models.preprocess.validate`: input validation (the checks of the convention above).
    * :mod:`~mofeas.models.preprocess.frames`: grasp rotation and translation, target centroid, yaw
      rotation and canonicalisation, the grasp-frame map and the per-grasp crops (local point crop, rotated
      voxel crop).
    * :mod:`~mofeas.models.preprocess.descriptors`: the pose descriptor, FPS, the occupancy grid and the
      swept-volume channel, with ``DESCRIPTOR_VERSION``.
    * :mod:`~mofeas.models.preprocess.clearance`: the gripper clearance features and the gripper geometry they
      measure (finger boxes, hand hull, jaw region).
    * :mod:`~mofeas.models.preprocess.module`: :class:`Preprocessor`, the ``nn.Module`` that composes them
      into what each family consumes, and :func:`collate`.

Their public names are re-exported here (``from mofeas.models import preprocess as pp; pp.Preprocessor``);
each is defined in its module only.
"""

from mofeas.models.preprocess.clearance import (
    CLEARANCE_FEATURES,
    CLEARANCE_POINTS,
    CLEARANCE_PREGRASP_POINTS,
    TABLE_CLEARANCE_M,
    box_cell_gaps,
    clearance_cells,
    encode_clearance,
    gripper_box_table,
    gripper_boxes,
    gripper_clearance,
    gripper_gaps,
    gripper_gaps_cells,
    gripper_geometry,
    hand_to_grasp,
    hull_cell_gaps,
    jaw_parameters,
    jaw_region_mask,
)
from mofeas.models.preprocess.descriptors import (
    DESCRIPTOR_VERSION,
    GRID_CHANNELS,
    POSE_DIM,
    SWEPT_HALF_THICKNESS_M,
    SWEPT_HALF_WIDTH_M,
    SWEPT_HAND_LENGTH_M,
    SWEPT_STANDOFF_M,
    farthest_point_sample,
    inside_swept_volume,
    occupancy_grid,
    pose_descriptor,
    swept_volume_grid,
    swept_volume_points,
)
from mofeas.models.preprocess.frames import (
    canonicalize_yaw,
    grasp_rotation,
    grasp_translation,
    local_crop,
    one_hot_segmentation,
    rotate_scene,
    rotated_crop,
    target_centroid,
    to_grasp_frame,
    yaw_rotation,
)
from mofeas.models.preprocess.module import SCENE_KEYS, Preprocessor, collate
from mofeas.models.preprocess.validate import (
    GRASP_WIDTH,
    NUM_CLASSES,
    validate_grasps,
    validate_inputs,
    validate_scene,
)

__all__ = [
    "CLEARANCE_FEATURES",
    "CLEARANCE_POINTS",
    "CLEARANCE_PREGRASP_POINTS",
    "DESCRIPTOR_VERSION",
    "GRASP_WIDTH",
    "GRID_CHANNELS",
    "NUM_CLASSES",
    "POSE_DIM",
    "SCENE_KEYS",
    "SWEPT_HALF_THICKNESS_M",
    "SWEPT_HALF_WIDTH_M",
    "SWEPT_HAND_LENGTH_M",
    "SWEPT_STANDOFF_M",
    "TABLE_CLEARANCE_M",
    "Preprocessor",
    "box_cell_gaps",
    "canonicalize_yaw",
    "clearance_cells",
    "collate",
    "encode_clearance",
    "farthest_point_sample",
    "grasp_rotation",
    "grasp_translation",
    "gripper_boxes",
    "gripper_clearance",
    "gripper_gaps",
    "gripper_gaps_cells",
    "gripper_box_table",
    "gripper_geometry",
    "hand_to_grasp",
    "hull_cell_gaps",
    "inside_swept_volume",
    "jaw_parameters",
    "jaw_region_mask",
    "local_crop",
    "occupancy_grid",
    "one_hot_segmentation",
    "pose_descriptor",
    "rotate_scene",
    "rotated_crop",
    "swept_volume_grid",
    "swept_volume_points",
    "target_centroid",
    "to_grasp_frame",
    "validate_grasps",
    "validate_inputs",
    "validate_scene",
    "yaw_rotation",
]
