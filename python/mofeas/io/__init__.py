# SPDX-License-Identifier: Apache-2.0
"""HDF5 shard and label files (``docs/shard-format.md``)."""

from mofeas.io.labels import (
    CAUSE_CLASSES,
    FAILURE_STAGES,
    LABELS_SCHEMA_VERSION,
    Cause,
    LabelFile,
    SceneLabels,
    find_label_file,
    label_file_path,
    read_labels,
    timings_file_path,
    write_labels,
)
from mofeas.io.shards import (
    GRASP_ARRAY_LEN,
    Grasps,
    Shard,
    ShardError,
    ShardScene,
    check_shard,
    grasp_to_pregrasp,
    grasp_to_tcp,
    iter_scenes,
    pack_grasps,
    read_scene,
    read_shard,
    read_shard_header,
    scene_key,
    segmentation_of,
    shard_keys,
    tcp_to_grasp,
    unpack_grasps,
    validate_scene,
    write_shard,
)

__all__ = [
    "FIXTURE_ID_BEGIN",
    "segmentation_of",
    "CAUSE_CLASSES",
    "Cause",
    "FAILURE_STAGES",
    "LABELS_SCHEMA_VERSION",
    "GRASP_ARRAY_LEN",
    "Grasps",
    "LabelFile",
    "SceneLabels",
    "Shard",
    "ShardError",
    "ShardScene",
    "find_label_file",
    "grasp_to_pregrasp",
    "grasp_to_tcp",
    "iter_scenes",
    "label_file_path",
    "pack_grasps",
    "read_labels",
    "check_shard",
    "read_scene",
    "read_shard",
    "read_shard_header",
    "scene_key",
    "shard_keys",
    "tcp_to_grasp",
    "timings_file_path",
    "unpack_grasps",
    "validate_scene",
    "write_labels",
    "write_shard",
]


def __getattr__(name: str):
    """``FIXTURE_ID_BEGIN`` and the other schema constants of :mod:`mofeas.io.shards`, read from the C++ schema
    on first use (so that ``import mofeas.io`` needs no compiled extension)."""
    from mofeas.io import shards

    if name in shards._SCHEMA_CONSTANTS:
        return getattr(shards, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
