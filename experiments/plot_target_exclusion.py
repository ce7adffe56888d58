#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Draws docs/figures/target_exclusion.png: the jaw rule's regions for one grasp, in the TCP frame's y-z plane
(y = finger travel, z = approach), from the shipped Panda's geometry (mofeas._core.jaw_region and the URDF's
finger boxes), with a sampled target (a 6 cm box on a ledge) and a distractor.

    .venv/bin/python experiments/plot_target_exclusion.py [--width 0.07] [--out docs/figures/target_exclusion.png]
"""

from __future__ import annotations

import argparse
import pathlib
import xml.etree.ElementTree as ET

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches as patches
import matplotlib.pyplot as plt
import mofeas._core as core
import numpy as np
from mofeas import labelling
from mofeas.robot import asset_dir, load_panda


def finger_boxes(width: float):
    """The left and right finger collision boxes (URDF) as (y, z) polygons in the TCP frame."""
    root = ET.parse(asset_dir() / "urdf" / "panda.urdf").getroot()
    joint_z = float(
        next(j for j in root.iter("joint") if j.get("name") == "panda_finger_joint1")
        .find("origin")
        .get("xyz")
        .split()[2]
    )
    tcp_z = float(
        next(j for j in root.iter("joint") if j.get("name") == "panda_hand_tcp_joint")
        .find("origin")
        .get("xyz")
        .split()[2]
    )
    polys = []
    for name, side in (("panda_leftfinger", 1.0), ("panda_rightfinger", -1.0)):
        link = next(li for li in root.iter("link") if li.get("name") == name)
        for c in link.iter("collision"):
            xyz = np.array([float(v) for v in c.find("origin").get("xyz").split()])
            roll = float(c.find("origin").get("rpy").split()[0])
            size = np.array([float(v) for v in c.find("geometry/box").get("size").split()])
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * size[1:] / 2
            rot = np.array([[np.cos(roll), -np.sin(roll)], [np.sin(roll), np.cos(roll)]])
            yz = corners @ rot.T + xyz[1:]
            yz[:, 0] += side * width / 2
            yz[:, 1] += joint_z - tcp_z
            polys.append(yz)
    return polys


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=float, default=0.07)
    parser.add_argument("--out", default="docs/figures/target_exclusion.png")
    args = parser.parse_args()
    w = args.width
    jaw = core.jaw_region(load_panda(), w)
    clearance = labelling.default_settings().target_clearance_m
    # Target: a 6 cm box whose top is 2 cm behind the fingertips, on a ledge 4 mm beyond them.
    tip = jaw["tip_z_m"]
    rng = np.random.default_rng(0)
    box = np.stack([rng.uniform(-0.03, 0.03, 900), rng.uniform(tip - 0.02, tip + 0.004, 900)], 1)
    box = box[(np.abs(np.abs(box[:, 0]) - 0.03) < 0.0015) | (box[:, 1] < tip - 0.0185)]
    ledge = np.stack([rng.uniform(-0.07, 0.07, 500), rng.uniform(tip + 0.004, tip + 0.016, 500)], 1)
    target = np.concatenate([box, ledge])
    inside = (
        (np.abs(target[:, 0]) < jaw["half_gap_m"]) & (target[:, 1] > jaw["palm_z_m"]) & (target[:, 1] <= tip)
    )
    distractor = np.stack([rng.uniform(0.062, 0.09, 150), rng.uniform(tip - 0.03, tip + 0.016, 150)], 1)

    fig, ax = plt.subplots(figsize=(7.5, 6))
    for poly in finger_boxes(w):
        ax.add_patch(patches.Polygon(poly, closed=True, fc="0.6", ec="k", lw=0.8))
    ax.add_patch(
        patches.Rectangle((-0.06, jaw["palm_z_m"] - 0.03), 0.12, 0.03, fc="0.8", ec="k", lw=0.8)
    )  # schematic hand
    ax.text(0.0, jaw["palm_z_m"] - 0.015, "hand (palm at z = %.1f mm)" % (1e3 * jaw["palm_z_m"]), ha="center")
    ax.add_patch(
        patches.Rectangle(
            (-jaw["half_gap_m"], jaw["palm_z_m"]),
            2 * jaw["half_gap_m"],
            tip - jaw["palm_z_m"],
            fc="tab:green",
            alpha=0.18,
            ec="tab:green",
            ls="--",
        )
    )
    ax.text(
        0.0,
        jaw["palm_z_m"] + 0.006,
        "jaw region: removed\n|y| < %.1f mm, |x| <= %.1f mm"  # noqa: UP031
        % (1e3 * jaw["half_gap_m"], 1e3 * jaw["half_breadth_m"]),
        ha="center",
        color="tab:green",
    )
    ax.scatter(
        target[inside, 0],
        target[inside, 1],
        s=4,
        c="tab:green",
        label="target, inside the jaw region: ignored",
    )
    ax.scatter(
        target[~inside, 0],
        target[~inside, 1],
        s=4,
        c="tab:blue",
        label=f"target elsewhere: points, blocking within {1e3 * clearance:g} mm",
    )
    for y, z in distractor:
        cell = (np.floor(y / 0.01) * 0.01, np.floor(z / 0.01) * 0.01)
        ax.add_patch(patches.Rectangle(cell, 0.01, 0.01, fc="tab:red", alpha=0.08, ec="none"))
    ax.scatter(
        distractor[:, 0], distractor[:, 1], s=4, c="tab:red", label="distractor: 1 cm voxels (unchanged)"
    )
    ax.axhline(tip, color="k", lw=0.5, ls=":")
    ax.text(-0.095, tip + 0.001, "fingertips", fontsize=8)
    ax.annotate("", xy=(0.085, tip - 0.035), xytext=(0.085, tip - 0.075), arrowprops=dict(arrowstyle="->"))
    ax.text(0.087, tip - 0.06, "approach\n(+z)", fontsize=8)
    ax.set_xlim(-0.1, 0.1)
    ax.set_ylim(jaw["palm_z_m"] - 0.035, tip + 0.025)
    ax.invert_yaxis()
    ax.set_aspect("equal")
    ax.set_xlabel("TCP y (finger travel), m")
    ax.set_ylabel("TCP z (approach), m")
    ax.set_title(f"Jaw rule at grasp width {1e3 * w:.0f} mm (the TCP frame at the grasp)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=8, ncol=1)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
