# SPDX-License-Identifier: Apache-2.0
"""Display names of the classifier families in tables and plots (one home; no torch, so the report modules that
only format tables need not load the models)."""

from __future__ import annotations

#: family key -> the name the tables print
FAMILY_DISPLAY_NAMES = {
    "nnet": "GraspFC-NNet",
    "conv3d": "GraspFC-Conv3D",
    "ptx": "GraspFC-PTX",
    "baseline": "Cheap checks (non-learned baseline)",
}


def display_name(family: str) -> str:
    """The table name of a family key (the key itself when unknown)."""
    return FAMILY_DISPLAY_NAMES.get(family, family)
