# SPDX-License-Identifier: Apache-2.0
"""Multi-frame registration of depth clouds, shared by the synthetic sensing (``mofeas.data.sensing``) and the
GraspNet-1Billion reader (``mofeas.data.graspnet``): back-projection, voxel downsampling with labels, FPFH
features (open3d), a seeded numpy RANSAC, and point-to-plane ICP (open3d) snapped to 1e-9.

The RANSAC stage is a small vectorised numpy implementation driven by the caller's seeded RNG, because open3d's
multithreaded RANSAC is not reproducible. ICP results are snapped to 1e-9 so floating-point reduction order
cannot leak into the output.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class RegistrationSettings:
    """Voxel sizes, feature, RANSAC and ICP settings of :func:`register_frame`."""

    voxel_m: float = 0.005
    feature_voxel_m: float = 0.012
    fpfh_radius_m: float = 0.06
    fpfh_max_nn: int = 50
    ransac_iterations: int = 1500
    ransac_inlier_m: float = 0.02
    icp_max_correspondence_m: tuple[float, ...] = (0.02, 0.008)
    icp_max_iterations: int = 40
    table_band_m: float = (
        0.008  # points this close to z = 0 (estimated frame) count as table for registration
    )
    registration_table_voxel_m: float = 0.03


def transform(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def snap_transform(T: np.ndarray, decimals: int = 9) -> np.ndarray:
    """Re-orthonormalises and rounds a rigid transform so tiny float differences cannot propagate."""
    u, _, vt = np.linalg.svd(T[:3, :3])
    R = u @ vt
    if np.linalg.det(R) < 0:
        u[:, -1] *= -1
        R = u @ vt
    out = np.eye(4)
    out[:3, :3] = np.round(R, decimals)
    out[:3, 3] = np.round(T[:3, 3], decimals)
    u, _, vt = np.linalg.svd(out[:3, :3])
    out[:3, :3] = u @ vt
    return out


def backproject(depth_mm: np.ndarray, K: np.ndarray, factor_depth: float = 1000.0):
    """Camera-frame points of valid pixels and the flat pixel indices they came from."""
    h, w = depth_mm.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    z = depth_mm.astype(np.float64) / factor_depth
    mask = z > 0
    x = (u - K[0, 2]) / K[0, 0] * z
    y = (v - K[1, 2]) / K[1, 1] * z
    pts = np.stack([x[mask], y[mask], z[mask]], axis=1)
    return pts, np.flatnonzero(mask.reshape(-1))


# ---------------------------------------------------------------------------------------------------------
# voxel downsampling with labels


def voxel_downsample(points: np.ndarray, labels: np.ndarray, voxel_m: float):
    """Centroid per voxel and the most frequent label in it (ties: the smallest label). Sorted by voxel."""
    if len(points) == 0:
        return np.zeros((0, 3)), np.zeros(0, np.int32)
    idx = np.floor(points / voxel_m).astype(np.int64) + (1 << 20)
    key = (idx[:, 0] << 42) | (idx[:, 1] << 21) | idx[:, 2]
    order = np.lexsort((labels, key))
    key_s, lab_s, pts_s = key[order], labels[order], points[order]
    starts = np.flatnonzero(np.r_[True, key_s[1:] != key_s[:-1]])
    counts = np.diff(np.r_[starts, len(key_s)])
    centroids = np.add.reduceat(pts_s, starts, axis=0) / counts[:, None]
    # label mode: runs of equal (key, label)
    run_starts = np.flatnonzero(np.r_[True, (key_s[1:] != key_s[:-1]) | (lab_s[1:] != lab_s[:-1])])
    run_len = np.diff(np.r_[run_starts, len(key_s)])
    run_voxel = np.searchsorted(starts, run_starts, side="right") - 1
    # longest run per voxel; ties go to the earliest run, i.e. the smallest label
    order_runs = np.lexsort((run_starts, -run_len))
    _, first_idx = np.unique(run_voxel[order_runs], return_index=True)
    first = order_runs[first_idx]
    mode = lab_s[run_starts[first]].astype(np.int32)
    return centroids, mode


# ---------------------------------------------------------------------------------------------------------
# registration


def _kabsch(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Batched least-squares rigid transforms mapping P onto Q: P, Q [B, N, 3] -> [B, 4, 4]."""
    pc, qc = P.mean(axis=1, keepdims=True), Q.mean(axis=1, keepdims=True)
    H = np.einsum("bni,bnj->bij", P - pc, Q - qc)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", Vt.transpose(0, 2, 1), U.transpose(0, 2, 1))))
    D = np.tile(np.eye(3), (len(P), 1, 1))
    D[:, 2, 2] = d
    R = np.einsum("bij,bjk,bkl->bil", Vt.transpose(0, 2, 1), D, U.transpose(0, 2, 1))
    T = np.tile(np.eye(4), (len(P), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = qc[:, 0] - np.einsum("bij,bj->bi", R, pc[:, 0])
    return T


def _features(points: np.ndarray, settings: RegistrationSettings, viewpoint: np.ndarray):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd = pcd.voxel_down_sample(settings.feature_voxel_m)
    pcd.estimate_normals(
        o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * settings.feature_voxel_m, max_nn=30)
    )
    pcd.orient_normals_towards_camera_location(viewpoint)
    fpfh = o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=settings.fpfh_radius_m, max_nn=settings.fpfh_max_nn)
    )
    return np.asarray(pcd.points), np.asarray(fpfh.data).T.copy()


def ransac_fpfh(src_pts, src_f, tgt_pts, tgt_f, rng: np.random.Generator, iterations: int, inlier_m: float):
    """Seeded RANSAC over mutual-nearest FPFH correspondences. Returns (T [4,4] or None, inlier count)."""
    from scipy.spatial import cKDTree

    if len(src_pts) < 3 or len(tgt_pts) < 3:
        return None, 0
    _, j = cKDTree(tgt_f).query(src_f, k=1)
    _, i_back = cKDTree(src_f).query(tgt_f, k=1)
    mutual = i_back[j] == np.arange(len(src_f))
    cs, ct = src_pts[mutual], tgt_pts[j[mutual]]
    n = len(cs)
    if n < 3:
        return None, 0
    samples = rng.integers(0, n, size=(iterations, 3))
    P, Q = cs[samples], ct[samples]
    dp = np.linalg.norm(P[:, [0, 1, 2]] - P[:, [1, 2, 0]], axis=2)
    dq = np.linalg.norm(Q[:, [0, 1, 2]] - Q[:, [1, 2, 0]], axis=2)
    ok = (np.minimum(dp, dq) > 0.9 * np.maximum(dp, dq)).all(axis=1) & (dp.min(axis=1) > 2 * inlier_m)
    if not ok.any():
        return None, 0
    T = _kabsch(P[ok], Q[ok])
    best_count, best_T = -1, None
    for start in range(0, len(T), 200):
        Tc = T[start : start + 200]
        moved = np.einsum("bij,nj->bni", Tc[:, :3, :3], cs) + Tc[:, None, :3, 3]
        counts = (np.linalg.norm(moved - ct[None], axis=2) < inlier_m).sum(axis=1)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best_T = int(counts[k]), Tc[k]
    inl = np.linalg.norm(transform(cs, best_T) - ct, axis=1) < inlier_m
    if inl.sum() >= 3:
        best_T = _kabsch(cs[inl][None], ct[inl][None])[0]
    return best_T, best_count


def _thin_table(points: np.ndarray, settings: RegistrationSettings) -> np.ndarray:
    low = points[:, 2] < settings.table_band_m
    table, _ = voxel_downsample(
        points[low], np.zeros(int(low.sum()), np.int32), settings.registration_table_voxel_m
    )
    return np.concatenate([table, points[~low]])


def register_frame(
    source: np.ndarray,
    target: np.ndarray,
    source_view: np.ndarray,
    target_view: np.ndarray,
    settings: RegistrationSettings,
    rng: np.random.Generator,
) -> np.ndarray:
    """Correction T (table frame) aligning ``source`` onto ``target``: FPFH + RANSAC, then point-to-plane ICP.

    RANSAC's answer is kept only if it explains more correspondences than the initial pose estimate does.
    """
    import open3d as o3d
    from scipy.spatial import cKDTree

    # The table plane dominates the points but pins only 3 of the 6 degrees of freedom; thin it out so the
    # objects' geometry decides the in-plane alignment.
    source, target = _thin_table(source, settings), _thin_table(target, settings)
    sp, sf = _features(source, settings, source_view)
    tp, tf = _features(target, settings, target_view)
    T_ransac, _ = ransac_fpfh(sp, sf, tp, tf, rng, settings.ransac_iterations, settings.ransac_inlier_m)
    tree = cKDTree(tp)

    def fitness(T):
        d, _ = tree.query(transform(sp, T), k=1, distance_upper_bound=settings.ransac_inlier_m)
        return int(np.isfinite(d).sum())

    init = np.eye(4)
    if T_ransac is not None and fitness(T_ransac) > fitness(init):
        init = T_ransac
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(source)).voxel_down_sample(settings.voxel_m)
    tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(target)).voxel_down_sample(settings.voxel_m)
    tgt.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * settings.voxel_m, max_nn=30))
    tgt.orient_normals_towards_camera_location(target_view)
    T = init
    for dist in settings.icp_max_correspondence_m:
        result = o3d.pipelines.registration.registration_icp(
            src,
            tgt,
            dist,
            T,
            o3d.pipelines.registration.TransformationEstimationPointToPlane(),
            o3d.pipelines.registration.ICPConvergenceCriteria(1e-10, 1e-10, settings.icp_max_iterations),
        )
        T = snap_transform(np.asarray(result.transformation))
    return T
