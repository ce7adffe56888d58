# SPDX-License-Identifier: Apache-2.0
"""The figure of one shard scene (``mofeas show``): the paper's four panels, rendered offscreen.

Panels: the cloud with the table; the foreground; a close-up of one grasp with its approach arrow; a top
view with all grasps and the robot base (a black triangle pointing along the base's x axis); optionally a
fifth with RRT-Connect's two trees (:func:`mofeas.audit.planner_trees`). Colours: target teal, distractors
orange, fixtures (shelves, cabinets, bins, overhangs) brown, table grey; grasps by the stage that decided
their label: feasible green, grasp IK red, pre-grasp IK pink, path (planner budget) blue, approach black
(grasps without labels are drawn purple).
"""

from __future__ import annotations

import numpy as np

TEAL, ORANGE, GREY, GREEN, RED, PURPLE = "#159a9c", "#f28e2b", "#b0b0b0", "#2ca02c", "#d62728", "#7b4fa0"
BROWN = "#8c6d31"
#: grasp colour per failure stage (mofeas.io.FAILURE_STAGES order; invalid input purple)
STAGE_COLOURS = {
    "none": GREEN,
    "ik": RED,
    "pregrasp_ik": "#e377c2",
    "path": "#1f77b4",
    "approach_collision": "#000000",
    "invalid_input": PURPLE,
}


def _gripper_lines(grasp_row: np.ndarray) -> list[np.ndarray]:
    """Polyline segments of a parallel-jaw gripper (graspnetAPI proportions) in the table frame."""
    from mofeas import grasp

    g = grasp.unpack_grasps(grasp_row[None])
    R, t, w, d = g.rotation[0], g.translation[0], g.width[0], g.depth[0]
    x, y = R[:, 0], R[:, 1]
    base = t - 0.02 * x
    lines = []
    for s in (-1, 1):
        lines.append(np.stack([base + s * w / 2 * y, t + d * x + s * w / 2 * y]))
    lines.append(np.stack([base - w / 2 * y, base + w / 2 * y]))
    lines.append(np.stack([base, base - 0.04 * x]))
    return lines


def render(
    scene,
    out_path: str,
    grasp_index=None,
    feasible=None,
    max_points: int = 20000,
    title: str = "",
    stages=None,
    trees=None,
) -> int:
    """Draws the four panels for one ``ShardScene`` into ``out_path``; returns the grasp index shown in the
    close-up."""
    import matplotlib.pyplot as plt

    fig, grasp_index = figure(scene, grasp_index, feasible, max_points, title, stages, trees)
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return grasp_index


def figure(
    scene, grasp_index=None, feasible=None, max_points: int = 20000, title: str = "", stages=None, trees=None
):
    """The figure of :func:`render` (matplotlib, Agg) and the grasp index of its close-up."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FormatStrFormatter, MaxNLocator

    pts, ids = scene.points, scene.object_ids
    g = scene.grasps
    if grasp_index is None:
        grasp_index = int(np.argmax(g[:, 0])) if len(g) else -1
    target = int(scene.grasp_object_ids[grasp_index]) if grasp_index >= 0 else None
    rng = np.random.default_rng(0)
    sub = rng.choice(len(pts), min(len(pts), max_points), replace=False) if len(pts) else np.zeros(0, int)
    p, i = pts[sub], ids[sub]
    from mofeas.io import FAILURE_STAGES, FIXTURE_ID_BEGIN

    colours = np.where(
        i < 0, GREY, np.where(i == target, TEAL, np.where(i >= FIXTURE_ID_BEGIN, BROWN, ORANGE))
    )

    def grasp_colour(k):
        if stages is not None:
            return STAGE_COLOURS.get(FAILURE_STAGES[int(stages[k])], PURPLE)
        if feasible is None:
            return PURPLE
        return GREEN if feasible[k] else RED

    panels = 5 if trees is not None else 4
    fig = plt.figure(figsize=(4 * panels, 4.4))
    ax1 = fig.add_subplot(1, panels, 1, projection="3d")
    ax1.scatter(p[:, 0], p[:, 1], p[:, 2], c=colours, s=0.5, depthshade=False)
    ax1.set_title("cloud with table")
    fg = i >= 0
    ax2 = fig.add_subplot(1, panels, 2, projection="3d")
    ax2.scatter(p[fg, 0], p[fg, 1], p[fg, 2], c=colours[fg], s=1.0, depthshade=False)
    ax2.set_title("foreground (fixtures brown)" if (i >= FIXTURE_ID_BEGIN).any() else "foreground")
    ax3 = fig.add_subplot(1, panels, 3, projection="3d")
    if grasp_index >= 0:
        t = g[grasp_index, 13:16]
        near = np.linalg.norm(p - t, axis=1) < 0.09
        ax3.scatter(p[near, 0], p[near, 1], p[near, 2], c=colours[near], s=3, depthshade=False)
        for seg in _gripper_lines(g[grasp_index]):
            ax3.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=grasp_colour(grasp_index), lw=2.5)
        x = g[grasp_index, 4:13].reshape(3, 3)[:, 0]
        start = t - 0.10 * x
        ax3.quiver(*start, *(0.08 * x), color="k", lw=1.5, arrow_length_ratio=0.25)
        for ax_set, c in zip((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim), t):
            ax_set(c - 0.09, c + 0.09)
        verdict = ""
        if stages is not None:
            verdict = f": {FAILURE_STAGES[int(stages[grasp_index])]}"
        elif feasible is not None:
            verdict = ": feasible" if feasible[grasp_index] else ": infeasible"
        ax3.set_title(f"grasp {grasp_index}{verdict} (score {g[grasp_index, 0]:.2f})")
        ax3.legend(
            handles=[
                Line2D([], [], color=grasp_colour(grasp_index), lw=2.5, label="gripper at the grasp"),
                Line2D([], [], color="k", lw=1.5, label="approach, from the pre-grasp"),
            ],
            fontsize=6,
            loc="upper left",
        )
    else:
        ax3.set_title("no grasps")
    ax4 = fig.add_subplot(1, panels, 4)
    ax4.scatter(p[:, 0], p[:, 1], c=colours, s=0.3)
    if len(g):
        cols = [grasp_colour(k) for k in range(len(g))]
        ax4.scatter(g[:, 13], g[:, 14], c=cols, s=8, marker="x", linewidths=0.8)
    base = np.asarray(scene.robot_base_pose, dtype=np.float64)
    heading = np.degrees(np.arctan2(base[1, 0], base[0, 0]))
    ax4.scatter([base[0, 3]], [base[1, 3]], marker=(3, 0, heading - 90), s=160, c="k")
    ax4.annotate("base", (base[0, 3], base[1, 3]), textcoords="offset points", xytext=(6, 6), fontsize=7)
    ax1.scatter([base[0, 3]], [base[1, 3]], [base[2, 3]], marker="^", s=60, c="k", depthshade=False)
    if stages is not None and len(g):
        present = [FAILURE_STAGES[int(k)] for k in np.unique(stages)]
        ax4.legend(
            handles=[
                Line2D([], [], marker="x", ls="", color=STAGE_COLOURS.get(n, PURPLE), label=n)
                for n in present
            ],
            fontsize=6,
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            title="grasps: deciding stage",
            title_fontsize=6,
        )
    ax4.set_aspect("equal")
    ax4.set_xlabel("x (m)")
    ax4.set_ylabel("y (m)")
    ax4.set_title("top view (table frame)")
    classes = [
        ("table", GREY, (i < 0).any()),
        ("grasp target", TEAL, (i == target).any()),
        ("other objects", ORANGE, ((i >= 0) & (i != target) & (i < FIXTURE_ID_BEGIN)).any()),
        ("fixtures", BROWN, (i >= FIXTURE_ID_BEGIN).any()),
    ]
    ax1.legend(
        handles=[Line2D([], [], marker="o", ls="", color=c, label=n) for n, c, on in classes if on]
        + [Line2D([], [], marker="^", ls="", color="k", label="robot base")],
        fontsize=6,
        loc="upper left",
    )
    axes3d = [ax1, ax2, ax3]
    if trees is not None:
        tcp, parent, tag = trees
        ax5 = fig.add_subplot(1, panels, 5, projection="3d")
        keep = i >= 0
        ax5.scatter(p[keep, 0], p[keep, 1], p[keep, 2], c=colours[keep], s=0.3, alpha=0.3, depthshade=False)
        for which, colour, name in (
            (1, "#1f77b4", "start tree (home)"),
            (2, "#d62728", "goal tree (pre-grasp)"),
        ):
            sel = np.flatnonzero((tag == which) & (parent >= 0))
            segs = np.stack([tcp[parent[sel]], tcp[sel]], axis=1) if len(sel) else np.zeros((0, 2, 3))
            for seg in segs:
                ax5.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=colour, lw=0.4)
            ax5.plot([], [], color=colour, label=f"{name}: {int((tag == which).sum())} nodes")
        ax5.legend(fontsize=6, loc="upper left")
        ax5.set_title(f"RRT-Connect trees, grasp {grasp_index}")
        axes3d.append(ax5)
    for ax in axes3d:
        # equal aspect: one cube of data around what is drawn, every axis at the same scale
        lo, hi = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()]).T
        half = 0.5 * max(float(np.max(hi - lo)), 1e-3)
        centre = 0.5 * (lo + hi)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(max(lo[2], centre[2] - half), max(lo[2], centre[2] - half) + 2 * half)
        ax.set_box_aspect((1.0, 1.0, 1.0))
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(4))
            axis.set_major_formatter(FormatStrFormatter("%.2f"))
            axis.set_tick_params(labelsize=6)
        ax.set_xlabel("x (m)", fontsize=7)
        ax.set_ylabel("y (m)", fontsize=7)
        ax.set_zlabel("z (m)", fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig, grasp_index
