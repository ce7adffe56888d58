# SPDX-License-Identifier: Apache-2.0
"""Simulated RGB-D sensing of a scene: depth rendered with open3d raycasting, sensor noise and dropout,
back-projection, multi-frame registration (FPFH features + RANSAC, then point-to-plane ICP; in
mofeas.data.registration, which the GraspNet reader shares), merging,
voxel downsampling and segmentation.

Registration follows the paper's recipe. Features (FPFH) and ICP come from open3d; the RANSAC stage is a
small vectorised numpy implementation driven by the scene's seeded RNG, because open3d's multithreaded
RANSAC is not reproducible. ICP results are snapped to 1e-9 so floating-point reduction order cannot leak
into the output.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from mofeas.data.registration import (  # noqa: F401  (re-exported: the registration's home is registration.py)
    RegistrationSettings,
    backproject,
    ransac_fpfh,
    register_frame,
    snap_transform,
    transform,
    voxel_downsample,
)
from mofeas.data.scenes import SynthScene


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """A pinhole depth camera with a simple noise model (sigma_z = a + b z^2, depth quantised to mm)."""

    name: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    noise_a_m: float
    noise_b_per_m: float
    dropout: float  # random pixel dropout rate
    grazing_cos: float  # rays hitting a surface flatter than this are dropped
    distance_m: float  # distance of the viewpoints from the scene centre

    def intrinsics(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def realsense(width: int = 320) -> CameraModel:
    """RealSense D435-like intrinsics (GraspNet's 1280x720 values, scaled to ``width``)."""
    s = width / 1280.0
    return CameraModel(
        "realsense",
        width,
        round(720 * s),
        927.17 * s,
        927.37 * s,
        651.32 * s,
        349.62 * s,
        0.0006,
        0.0012,
        0.02,
        0.12,
        0.62,
    )


def kinect(width: int = 320) -> CameraModel:
    """Azure Kinect-like intrinsics (GraspNet's 1280x720 values, scaled to ``width``)."""
    s = width / 1280.0
    return CameraModel(
        "kinect",
        width,
        round(720 * s),
        631.55 * s,
        631.21 * s,
        638.43 * s,
        366.50 * s,
        0.0005,
        0.0010,
        0.03,
        0.15,
        0.72,
    )


@dataclasses.dataclass(frozen=True)
class SensingSettings(RegistrationSettings):
    """The synthetic sensing's settings: cameras, noise and fusion, on top of the registration's."""

    frames: int = 40  # K frames per camera
    image_width: int = 320
    frames_per_cloud: int = 3  # each (camera, frame) cloud fuses this many consecutive aligned frames
    table_voxel_m: float = 0.015  # the table is kept coarser: it is a plane, and it dominates the point count
    pose_noise_translation_m: float = 0.012
    pose_noise_rotation_rad: float = 0.03
    #: a frame whose registration leaves its points further than this from where they belong (95th percentile,
    #: measured against the true camera pose) is a failed registration: it is left out of the model and of
    #: every fused cloud, as a real pipeline's fitness check would reject it (issue 12: such ghosts of the scene,
    #: 5-20 cm off, blocked grasps with geometry that is not there). 0 keeps every frame.
    max_registration_error_m: float = 0.005
    azimuth_span_rad: float = np.deg2rad(120.0)
    elevation_rad: tuple[float, float] = (np.deg2rad(45.0), np.deg2rad(70.0))


@dataclasses.dataclass
class SensedFrame:
    camera: str
    frame: int
    true_pose: np.ndarray  # T_table_cam (ground truth)
    initial_pose: np.ndarray  # perturbed estimate before registration
    aligned_pose: np.ndarray  # after registration
    points: np.ndarray  # [N, 3] float64, table frame, after registration
    object_ids: np.ndarray  # [N] int32, -1 table
    depth_mm: np.ndarray  # [H, W] uint16 (as GraspNet stores depth)
    label: np.ndarray  # [H, W] uint8, 0 background/table, object id + 1 (as GraspNet's label PNGs)
    #: 95th percentile of the points' displacement from their true place after registration (0 for frame 0)
    registration_error_m: float = 0.0
    #: False: a failed registration (SensingSettings.max_registration_error_m), left out of the fused clouds
    registered: bool = True


@dataclasses.dataclass
class Timings:
    rendering_s: float = 0.0
    registration_s: float = 0.0
    merging_s: float = 0.0
    grasps_s: float = 0.0
    layout_s: float = 0.0
    writing_s: float = 0.0

    def add(self, other: Timings) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


# ---------------------------------------------------------------------------------------------------------
# geometry helpers


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """T_table_cam for an OpenCV camera (z forward, y down) at ``eye`` looking at ``target``."""
    z = target - eye
    z = z / np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.array([0.0, -1.0, 0.0])
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def rotation_from_axis_angle(axis_angle: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(axis_angle))
    if angle < 1e-15:
        return np.eye(3)
    k = axis_angle / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def camera_trajectory(
    scene: SynthScene, camera: CameraModel, settings: SensingSettings, camera_index: int
) -> list:
    """True camera poses of the K frames: an arc on the robot's side of the table, looking at the scene."""
    centre = np.array([0.0, 0.0, 0.04]) if scene.view_centre is None else np.asarray(scene.view_centre, float)
    span_y = float(np.ptp(scene.region_centres[:, 1])) + 2 * 0.21
    span_y = max(span_y, 2 * max((abs(o.mesh.bounds[:, 1]).max() for o in scene.objects), default=0.2))
    if scene.view_distance_m is not None:  # a structured family frames its fixture
        distance = camera.distance_m / 0.62 * scene.view_distance_m
    else:
        distance = camera.distance_m * max(1.0, span_y / 0.5)
    k = settings.frames
    poses = []
    for j in range(k):
        u = 0.5 if k == 1 else j / (k - 1)
        azimuth = np.pi + (u - 0.5) * settings.azimuth_span_rad + camera_index * 0.15
        lo, hi = settings.elevation_rad if scene.view_elevation_rad is None else scene.view_elevation_rad
        elevation = lo + (hi - lo) * (0.5 + 0.5 * np.sin(2 * np.pi * u + camera_index))
        eye = centre + distance * np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        poses.append(look_at(eye, centre))
    return poses


# ---------------------------------------------------------------------------------------------------------
# rendering


class SceneRenderer:
    """open3d RaycastingScene of the table and the objects; geometry 0 is the table."""

    def __init__(self, scene: SynthScene):
        import open3d as o3d

        self._o3d = o3d
        self.scene = scene
        self.raycaster = o3d.t.geometry.RaycastingScene()
        from mofeas.io.shards import FIXTURE_ID_BEGIN

        fixtures = list(scene.fixtures or [])
        meshes = [scene.table_mesh()] + [o.mesh for o in scene.objects] + [f.mesh() for f in fixtures]
        for m in meshes:
            self.raycaster.add_triangles(
                o3d.core.Tensor(np.asarray(m.vertices, np.float32)),
                o3d.core.Tensor(np.asarray(m.faces, np.uint32)),
            )
        # fixture j of the truth group (the table top is 0) is labelled FIXTURE_ID_BEGIN + j
        self.geometry_labels = np.array(
            [-1]
            + [o.object_id for o in scene.objects]
            + [FIXTURE_ID_BEGIN + 1 + j for j in range(len(fixtures))],
            dtype=np.int32,
        )

    def render(self, camera: CameraModel, T_table_cam: np.ndarray):
        """Noise-free z-depth [H, W] (0 where nothing is hit), object ids (-2 none, -1 table), cos of incidence."""
        o3d = self._o3d
        u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
        dirs_cam = np.stack(
            [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u, float)], -1
        )
        dirs = dirs_cam.reshape(-1, 3) @ T_table_cam[:3, :3].T
        rays = np.concatenate([np.broadcast_to(T_table_cam[:3, 3], dirs.shape), dirs], axis=1).astype(
            np.float32
        )
        hit = self.raycaster.cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy().astype(np.float64)  # z-depth, since dirs have unit z in the camera frame
        gid = hit["geometry_ids"].numpy().astype(np.int64)
        normals = hit["primitive_normals"].numpy().astype(np.float64)
        valid = np.isfinite(t)
        ids = np.full(t.shape, -2, dtype=np.int32)
        ids[valid] = self.geometry_labels[gid[valid]]
        unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        cos = np.abs(np.einsum("ij,ij->i", unit, normals))
        depth = np.where(valid, t, 0.0)
        shape = (camera.height, camera.width)
        return depth.reshape(shape), ids.reshape(shape), cos.reshape(shape)


def add_sensor_noise(
    depth: np.ndarray, cos: np.ndarray, camera: CameraModel, rng: np.random.Generator
) -> np.ndarray:
    """Noisy depth in mm (uint16, 0 = no return): Gaussian z noise, random and grazing-angle dropout."""
    sigma = camera.noise_a_m + camera.noise_b_per_m * depth**2
    noisy = depth + rng.standard_normal(depth.shape) * sigma
    drop = (rng.random(depth.shape) < camera.dropout) | (cos < camera.grazing_cos) | (depth <= 0)
    mm = np.clip(np.rint(noisy * 1000.0), 0, 65535).astype(np.uint16)
    mm[drop] = 0
    return mm


def random_pose_perturbation(rng: np.random.Generator, settings: SensingSettings) -> np.ndarray:
    T = np.eye(4)
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    T[:3, :3] = rotation_from_axis_angle(axis * rng.normal(0.0, settings.pose_noise_rotation_rad))
    T[:3, 3] = rng.normal(0.0, settings.pose_noise_translation_m / np.sqrt(3), 3)
    return T


def sense_camera(
    renderer: SceneRenderer,
    camera: CameraModel,
    camera_index: int,
    settings: SensingSettings,
    rng: np.random.Generator,
    timings: Timings,
) -> list[SensedFrame]:
    """Renders the K frames of one camera and aligns frames 1.. onto the growing model (frame 0 calibrated)."""
    poses = camera_trajectory(renderer.scene, camera, settings, camera_index)
    K = camera.intrinsics()
    frames: list[SensedFrame] = []
    model_points: list[np.ndarray] = []
    for j, T_true in enumerate(poses):
        t0 = time.perf_counter()
        depth, ids, cos = renderer.render(camera, T_true)
        depth_mm = add_sensor_noise(depth, cos, camera, rng)
        pts_cam, pix = backproject(depth_mm, K)
        labels = ids.reshape(-1)[pix]
        keep = labels >= -1
        pts_cam, labels = pts_cam[keep], labels[keep]
        label_png = np.where((ids >= 0) & (ids < 255), ids + 1, 0).astype(np.uint8)  # fixtures: background
        timings.rendering_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        T_init = T_true if j == 0 else T_true @ random_pose_perturbation(rng, settings)
        pts = transform(pts_cam, T_init)
        error = 0.0
        if j == 0:
            T_aligned = T_true
        else:
            model = np.concatenate(model_points)
            correction = register_frame(pts, model, T_init[:3, 3], poses[0][:3, 3], settings, rng)
            T_aligned = snap_transform(correction @ T_init)
            pts = transform(pts_cam, T_aligned)
            if len(pts):
                error = float(np.percentile(np.linalg.norm(pts - transform(pts_cam, T_true), axis=1), 95))
        registered = not (settings.max_registration_error_m > 0 and error > settings.max_registration_error_m)
        if registered:
            model_points.append(pts)
        if len(model_points) > 1:  # keep the model small
            merged = np.concatenate(model_points)
            merged, _ = voxel_downsample(merged, np.zeros(len(merged), np.int32), settings.voxel_m)
            model_points = [merged]
        timings.registration_s += time.perf_counter() - t0
        frames.append(
            SensedFrame(
                camera.name,
                j,
                T_true,
                T_init,
                T_aligned,
                pts,
                labels.astype(np.int32),
                depth_mm,
                label_png,
                error,
                registered,
            )
        )
    return frames


def tile_cloud(
    points: np.ndarray, object_ids: np.ndarray, offsets_y, table_voxel_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """A captured cloud repeated at each y offset (a tiled scene, ``scenes.observed_tile``). Object points are
    copied as they are (the copies do not overlap); the table, whose stretches overlap, is voxel-downsampled
    again. Returns (points float32 [P, 3], object_ids int32 [P]); one offset of 0 returns the input."""
    offsets = [float(d) for d in offsets_y]
    if offsets == [0.0]:
        return points, object_ids
    P = np.concatenate([points.astype(np.float64) + np.array([0.0, dy, 0.0]) for dy in offsets])
    ids = np.tile(object_ids, len(offsets))
    table = ids == -1
    tp, ti = voxel_downsample(P[table], ids[table], table_voxel_m)
    return (
        np.concatenate([tp, P[~table]]).astype(np.float32),
        np.concatenate([ti, ids[~table]]).astype(np.int32),
    )


def fuse_window(
    frames: list[SensedFrame],
    start: int,
    count: int,
    voxel_m: float,
    scene: SynthScene,
    table_voxel_m: float | None = None,
    fixture_voxel_m: float = 0.01,
):
    """The cloud of (camera, frame ``start``): frames start..start+count-1 (cyclic), merged, voxel-downsampled,
    cropped to the table top and above. Frames whose registration failed (``SensedFrame.registered``) are left
    out; a window with none left falls back to the camera's calibrated frame 0. Returns (points float32 [P,3],
    object_ids int32 [P])."""
    k = len(frames)
    sel = [frames[(start + i) % k] for i in range(min(count, k))]
    sel = [f for f in sel if f.registered] or [frames[0]]
    pts = np.concatenate([f.points for f in sel])
    ids = np.concatenate([f.object_ids for f in sel])
    top = max([0.5] + [float(f.mesh().bounds[1, 2]) + 0.01 for f in (scene.fixtures or [])])
    crop = (
        (pts[:, 2] > -0.01)
        & (pts[:, 2] < top)
        & (np.abs(pts[:, 0]) <= scene.table_half_x_m + 0.01)
        & (np.abs(pts[:, 1]) <= scene.table_half_y_m + 0.01)
    )
    pts, ids = pts[crop], ids[crop]
    from mofeas.io.shards import FIXTURE_ID_BEGIN

    table = ids == -1
    fixture = ids >= FIXTURE_ID_BEGIN
    tp, ti = voxel_downsample(pts[table], ids[table], table_voxel_m or voxel_m)
    op, oi = voxel_downsample(pts[~table & ~fixture], ids[~table & ~fixture], voxel_m)
    parts_p, parts_i = [tp, op], [ti, oi]
    if (
        fixture.any()
    ):  # fixtures are planes like the table: 1 cm keeps them solid in the labeller's 1 cm octree
        fp, fi = voxel_downsample(pts[fixture], ids[fixture], fixture_voxel_m)
        parts_p.append(fp)
        parts_i.append(fi)
    return np.concatenate(parts_p).astype(np.float32), np.concatenate(parts_i).astype(np.int32)
