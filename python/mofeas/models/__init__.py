# SPDX-License-Identifier: Apache-2.0
"""GraspFC feasibility classifiers (NNet, Conv3D, PTX), their shared preprocessing, training and export."""

from __future__ import annotations

import dataclasses
from typing import Any

from torch import nn

from mofeas.models.conv3d import Conv3DConfig, GraspFCConv3D
from mofeas.models.nnet import GraspFCNNet, NNetConfig
from mofeas.models.preprocess.descriptors import DESCRIPTOR_VERSION
from mofeas.models.preprocess.module import Preprocessor
from mofeas.models.ptx import GraspFCPTX, PTXConfig

FAMILIES: dict[str, tuple[type, type]] = {
    "nnet": (NNetConfig, GraspFCNNet),
    "conv3d": (Conv3DConfig, GraspFCConv3D),
    "ptx": (PTXConfig, GraspFCPTX),
}

# The paper's parameter counts for the main configurations (Appendix, model configurations).
PAPER_PARAMETERS = {"nnet": 1.65e6, "conv3d": 9.7e6, "ptx": 9.0e6}


def make_config(family: str, overrides: dict[str, Any] | None = None):
    """The family's config dataclass with ``overrides`` applied (lists become tuples)."""
    if family not in FAMILIES:
        raise ValueError(f"unknown model family {family!r}; choose one of {sorted(FAMILIES)}")
    cls = FAMILIES[family][0]
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in (overrides or {}).items():
        if key not in names:
            raise ValueError(f"{family} config has no field {key!r}; fields: {sorted(names)}")
        kwargs[key] = tuple(value) if isinstance(value, list) else value
    return cls(**kwargs)


def build_model(family: str, config) -> nn.Module:
    return FAMILIES[family][1](config)


def build_preprocessor(family: str, config, canonicalize: bool = False) -> Preprocessor:
    """The preprocessing module that produces exactly what ``family`` consumes."""
    if family == "nnet":
        return Preprocessor(
            num_points=config.num_points if config.use_global else 0,
            crop_points=config.crop_points if config.use_local else 0,
            crop_radius=config.crop_radius,
            canonicalize=canonicalize,
            clearance=config.use_clearance,
            clearance_rule=config.clearance_rule,
        )
    if family == "conv3d":
        return Preprocessor(
            grid_size=config.grid_size,
            grid_resolution=config.grid_resolution,
            rot_crop_size=config.rot_crop_size if config.use_crop else 0,
            rot_crop_extent=config.rot_crop_extent,
            swept=config.swept,
            canonicalize=canonicalize,
            clearance=config.use_clearance,
            clearance_rule=config.clearance_rule,
        )
    if family == "ptx":
        return Preprocessor(
            num_points=config.num_points,
            swept=config.swept,
            canonicalize=canonicalize,
            clearance=config.use_clearance,
            clearance_rule=config.clearance_rule,
        )
    raise ValueError(f"unknown model family {family!r}")


__all__ = [
    "DESCRIPTOR_VERSION",
    "FAMILIES",
    "PAPER_PARAMETERS",
    "Conv3DConfig",
    "GraspFCConv3D",
    "GraspFCNNet",
    "GraspFCPTX",
    "NNetConfig",
    "PTXConfig",
    "Preprocessor",
    "build_model",
    "build_preprocessor",
    "make_config",
]
