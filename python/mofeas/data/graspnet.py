# SPDX-License-Identifier: Apache-2.0
"""Reader for a GraspNet-1Billion dataset folder, producing mofeas shards.

Layout read (as distributed by graspnet.net and read by graspnetAPI)::

    scenes/scene_%04d/object_id_list.txt
    scenes/scene_%04d/{realsense,kinect}/{camK.npy, camera_poses.npy, cam0_wrt_table.npy}
    scenes/scene_%04d/{realsense,kinect}/depth/%04d.png      uint16, millimetres (meta factor_depth)
    scenes/scene_%04d/{realsense,kinect}/label/%04d.png      0 background, object id + 1
    scenes/scene_%04d/{realsense,kinect}/meta/%04d.mat       poses [3,4,n] (camera frame), cls_indexes (id+1),
                                                             intrinsic_matrix, factor_depth
    scenes/scene_%04d/{realsense,kinect}/annotations/%04d.xml (not needed: meta holds the same poses)
    grasp_label/%03d_labels.npz    points [Np,3], offsets [Np,V,A,D,3] (angle, depth, width), scores [Np,V,A,D]
                                   (friction coefficient; <= 0 invalid)
    collision_label/scene_%04d/collision_labels.npz   arr_i [Np,V,A,D] bool, i in object_id_list order
    models/%03d/                   object meshes (not needed for shards)

The table frame of annotation ``ann`` is ``cam0_wrt_table @ camera_poses[ann]`` (camera -> table). Grasps follow
graspnetAPI's ``loadGrasp``: keep ``0 < friction <= 0.4`` and not colliding, ``score = 1.1 - friction``, the
approach is the negated template view (a Fibonacci sphere of V views), rotated in-plane by the angle.
Grasps wider than the Panda's 8 cm opening are dropped (GraspNet's own gripper opens 10 cm).
Every missing or malformed file raises :class:`GraspNetError` naming its path.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Sequence

import numpy as np

from mofeas import grasp as grasp_rule
from mofeas.data import grasps as grasp_mod
from mofeas.io import shards

SPLITS = {
    "train": range(100),
    "seen": range(100, 130),
    "similar": range(130, 160),
    "novel": range(160, 190),
}
_ALIASES = {"test_seen": "seen", "test_similar": "similar", "test_novel": "novel"}
CAMERAS = ("realsense", "kinect")
GRASP_HEIGHT_M = 0.02
NUM_ANNOTATIONS = 256


class GraspNetError(shards.ShardError):
    """A GraspNet file that is missing or malformed (a ``ValueError`` naming the path)."""


def split_scene_ids(split: str) -> list[int]:
    """GraspNet scene ids of a split: train 0-99, seen 100-129, similar 130-159, novel 160-189."""
    key = _ALIASES.get(split, split)
    if key not in SPLITS:
        raise ValueError(f"unknown GraspNet split {split!r}; expected one of {', '.join(SPLITS)}")
    return list(SPLITS[key])


def generate_views(n: int) -> np.ndarray:
    """The ``n`` template view directions graspnetAPI uses: a Fibonacci lattice on the unit sphere."""
    phi = (np.sqrt(5.0) - 1.0) / 2.0
    i = np.arange(n, dtype=np.float64)
    z = (2.0 * i + 1.0) / n - 1.0
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(2.0 * np.pi * i * phi), r * np.sin(2.0 * np.pi * i * phi), z], axis=1)


def approach_angle_to_rotation(approach: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Grasp rotations [N,3,3] from approach vectors [N,3] and in-plane angles [N] (graspnetAPI convention):
    x = approach, y = (-x_y, x_x, 0) normalised (or +Y when x is vertical), z = x cross y, then a rotation
    by ``angle`` about x."""
    x = approach / np.linalg.norm(approach, axis=1, keepdims=True)
    y = np.stack([-x[:, 1], x[:, 0], np.zeros(len(x))], axis=1)
    vertical = np.linalg.norm(y, axis=1) == 0
    y[vertical] = (0.0, 1.0, 0.0)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    z = np.cross(x, y)
    base = np.stack([x, y, z], axis=2)
    c, s = np.cos(angle), np.sin(angle)
    spin = np.zeros((len(x), 3, 3))
    spin[:, 0, 0] = 1.0
    spin[:, 1, 1], spin[:, 1, 2], spin[:, 2, 1], spin[:, 2, 2] = c, -s, s, c
    return base @ spin


def _decode_object_grasps(points, offsets, friction, collision, friction_max: float):
    """Object-frame grasps kept by ``loadGrasp``'s rule (0 < friction <= max, not colliding), minus those wider
    than the Panda's 8 cm opening: (R [G,3,3], t [G,3], width, depth, score)."""
    # in the labels' own float32: mu == 0.4 is kept for friction_max 0.4 whether it came as a Python float or
    # a numpy float64 (a float64 comparison would drop float32(0.4) = 0.4000000059)
    keep = (friction > 0) & (friction <= np.float32(friction_max)) & ~collision
    keep &= offsets[..., 2] <= shards.PANDA_MAX_OPENING_M
    ip, iv, ia, idp = np.nonzero(keep)
    views = generate_views(offsets.shape[1])
    sel = offsets[ip, iv, ia, idp].astype(np.float64)
    R_obj = approach_angle_to_rotation(-views[iv], sel[:, 0])
    score = 1.1 - friction[ip, iv, ia, idp].astype(np.float64)
    return R_obj, points[ip].astype(np.float64), sel[:, 2], sel[:, 1], score


@dataclasses.dataclass
class GraspNetFrame:
    scene_id: int
    camera: str
    ann_id: int
    T_table_cam: np.ndarray
    points: np.ndarray  # [N,3] table frame
    object_ids: np.ndarray  # [N] -1 table/background
    object_poses: dict[int, np.ndarray]  # object id -> T_table_obj


class GraspNetDataset:
    """Random access to one GraspNet-1Billion root folder."""

    def __init__(self, root: str | pathlib.Path):
        self.root = pathlib.Path(root)
        self._grasp_cache: dict[int, tuple] = {}
        self._collision_cache: tuple = (None, ())
        self._decoded: dict[tuple, tuple] = {}
        if not self.root.is_dir():
            raise GraspNetError(f"{self.root}: GraspNet root folder not found")

    # ---- paths and raw files
    def scene_dir(self, scene_id: int) -> pathlib.Path:
        """``<root>/scenes/scene_NNNN``; a scene this root does not have is named as such."""
        path = self.root / "scenes" / f"scene_{scene_id:04d}"
        if not path.is_dir():
            raise GraspNetError(f"{path}: no scene {scene_id} in this GraspNet root (no such folder)")
        return path

    def camera_dir(self, scene_id: int, camera: str) -> pathlib.Path:
        if camera not in CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; expected realsense or kinect")
        return self.scene_dir(scene_id) / camera

    @staticmethod
    def _need(path: pathlib.Path) -> pathlib.Path:
        if not path.is_file():
            raise GraspNetError(f"{path}: missing file")
        return path

    def _npy(self, path: pathlib.Path, shape_tail: tuple[int, ...]) -> np.ndarray:
        try:
            arr = np.load(self._need(path), allow_pickle=False)
        except GraspNetError:
            raise
        except Exception as e:
            raise GraspNetError(f"{path}: unreadable .npy ({type(e).__name__}: {e})") from e
        if arr.shape[arr.ndim - len(shape_tail) :] != shape_tail or not np.isfinite(arr).all():
            raise GraspNetError(
                f"{path}: expected finite array of shape [..., {shape_tail}], got {arr.shape}"
            )
        return arr.astype(np.float64)

    def object_id_list(self, scene_id: int) -> list[int]:
        path = self._need(self.scene_dir(scene_id) / "object_id_list.txt")
        try:
            ids = [int(line) for line in path.read_text().split()]
        except ValueError as e:
            raise GraspNetError(f"{path}: not a list of integers ({e})") from e
        if not ids or any(not 0 <= i < 88 for i in ids):
            raise GraspNetError(f"{path}: object ids must be in [0, 88), got {ids}")
        return ids

    def camK(self, scene_id: int, camera: str) -> np.ndarray:
        return self._npy(self.camera_dir(scene_id, camera) / "camK.npy", (3, 3))

    def camera_poses(self, scene_id: int, camera: str) -> np.ndarray:
        return self._npy(self.camera_dir(scene_id, camera) / "camera_poses.npy", (4, 4))

    def cam0_wrt_table(self, scene_id: int, camera: str) -> np.ndarray:
        return self._npy(self.camera_dir(scene_id, camera) / "cam0_wrt_table.npy", (4, 4))

    def table_from_camera(self, scene_id: int, camera: str, ann_id: int) -> np.ndarray:
        """T_table_cam = cam0_wrt_table @ camera_poses[ann]."""
        poses = self.camera_poses(scene_id, camera)
        if not 0 <= ann_id < len(poses):
            raise GraspNetError(
                f"{self.camera_dir(scene_id, camera) / 'camera_poses.npy'}: no pose for annotation "
                f"{ann_id} (has {len(poses)})"
            )
        return self.cam0_wrt_table(scene_id, camera) @ poses[ann_id]

    def _png(self, path: pathlib.Path) -> np.ndarray:
        from PIL import Image

        try:
            with Image.open(self._need(path)) as im:
                return np.array(im)
        except GraspNetError:
            raise
        except Exception as e:
            raise GraspNetError(f"{path}: unreadable PNG ({type(e).__name__}: {e})") from e

    def depth(self, scene_id: int, camera: str, ann_id: int) -> np.ndarray:
        """Raw depth image (uint16, millimetres for factor_depth 1000)."""
        path = self.camera_dir(scene_id, camera) / "depth" / f"{ann_id:04d}.png"
        d = self._png(path)
        if d.ndim != 2 or d.dtype.kind not in "iu" or d.dtype.itemsize < 2:
            raise GraspNetError(
                f"{path}: expected a single-channel 16-bit depth PNG, got {d.dtype} {d.shape}"
            )
        return d.astype(np.uint16)

    def label(self, scene_id: int, camera: str, ann_id: int) -> np.ndarray:
        path = self.camera_dir(scene_id, camera) / "label" / f"{ann_id:04d}.png"
        lab = self._png(path)
        if lab.ndim != 2:
            raise GraspNetError(f"{path}: expected a single-channel label PNG, got shape {lab.shape}")
        return lab.astype(np.int32)

    def meta(self, scene_id: int, camera: str, ann_id: int) -> dict:
        """poses [n,4,4] (object -> camera), object ids [n] (0-based), intrinsics [3,3], factor_depth."""
        import scipy.io

        path = self._need(self.camera_dir(scene_id, camera) / "meta" / f"{ann_id:04d}.mat")
        try:
            m = scipy.io.loadmat(path)
        except Exception as e:
            raise GraspNetError(f"{path}: unreadable .mat ({type(e).__name__}: {e})") from e
        for key in ("poses", "cls_indexes", "intrinsic_matrix", "factor_depth"):
            if key not in m:
                raise GraspNetError(f"{path}: field '{key}' missing")
        poses = np.asarray(m["poses"], dtype=np.float64)
        cls = np.asarray(m["cls_indexes"]).reshape(-1).astype(np.int64)
        if poses.ndim == 2:
            poses = poses[:, :, None]
        if poses.shape[:2] != (3, 4) or poses.shape[2] != len(cls) or not np.isfinite(poses).all():
            raise GraspNetError(f"{path}: field 'poses' must be finite [3, 4, {len(cls)}], got {poses.shape}")
        if (cls < 1).any() or (cls > 88).any():
            raise GraspNetError(
                f"{path}: field 'cls_indexes' must be object id + 1 in [1, 88], got {cls.tolist()}"
            )
        factor = float(np.asarray(m["factor_depth"]).reshape(-1)[0])
        if not factor > 0:
            raise GraspNetError(f"{path}: field 'factor_depth' must be > 0, got {factor}")
        T = np.tile(np.eye(4), (len(cls), 1, 1))
        T[:, :3, :] = np.transpose(poses, (2, 0, 1))
        return {
            "poses": T,
            "object_ids": cls - 1,
            "intrinsic_matrix": np.asarray(m["intrinsic_matrix"], float),
            "factor_depth": factor,
        }

    def grasp_labels(self, object_id: int):
        """(points [Np,3], offsets [Np,V,A,D,3], friction [Np,V,A,D]) of one object (object frame). Cached."""
        if object_id not in self._grasp_cache:
            if len(self._grasp_cache) >= 16:
                self._grasp_cache.pop(next(iter(self._grasp_cache)))
            self._grasp_cache[object_id] = self._load_grasp_labels(object_id)
        return self._grasp_cache[object_id]

    def _load_grasp_labels(self, object_id: int):
        path = self._need(self.root / "grasp_label" / f"{object_id:03d}_labels.npz")
        try:
            with np.load(path, allow_pickle=False) as f:
                missing = [k for k in ("points", "offsets", "scores") if k not in f.files]
                if missing:
                    raise GraspNetError(f"{path}: field(s) {missing} missing (has {f.files})")
                points, offsets, scores = (f[k].astype(np.float32) for k in ("points", "offsets", "scores"))
        except GraspNetError:
            raise
        except Exception as e:
            raise GraspNetError(f"{path}: unreadable .npz ({type(e).__name__}: {e})") from e
        if points.ndim != 2 or points.shape[1] != 3:
            raise GraspNetError(f"{path}: field 'points' must be [Np, 3], got {points.shape}")
        if offsets.ndim != 5 or offsets.shape[0] != len(points) or offsets.shape[-1] != 3:
            raise GraspNetError(f"{path}: field 'offsets' must be [Np, V, A, D, 3], got {offsets.shape}")
        if scores.shape != offsets.shape[:4]:
            raise GraspNetError(f"{path}: field 'scores' must be {offsets.shape[:4]}, got {scores.shape}")
        return points, offsets, scores

    def collision_labels(self, scene_id: int) -> tuple[np.ndarray, ...]:
        """The collision masks of a scene, one per object in ``object_id_list`` order. Cached (last scene)."""
        if self._collision_cache[0] != scene_id:
            self._collision_cache = (scene_id, self._load_collision_labels(scene_id))
        return self._collision_cache[1]

    def _load_collision_labels(self, scene_id: int) -> tuple[np.ndarray, ...]:
        path = self._need(self.root / "collision_label" / f"scene_{scene_id:04d}" / "collision_labels.npz")
        try:
            with np.load(path, allow_pickle=False) as f:
                n = len(f.files)
                names = [f"arr_{i}" for i in range(n)]
                if sorted(f.files) != sorted(names):
                    raise GraspNetError(f"{path}: expected fields arr_0..arr_{n - 1}, got {f.files}")
                return tuple(f[k].astype(bool) for k in names)
        except GraspNetError:
            raise
        except Exception as e:
            raise GraspNetError(f"{path}: unreadable .npz ({type(e).__name__}: {e})") from e

    # ---- decoded data
    def frame(self, scene_id: int, camera: str, ann_id: int) -> GraspNetFrame:
        """Table-frame cloud of one annotation with per-point object ids (-1 table/background)."""
        depth = self.depth(scene_id, camera, ann_id)
        label = self.label(scene_id, camera, ann_id)
        meta = self.meta(scene_id, camera, ann_id)
        K = self.camK(scene_id, camera)
        if label.shape != depth.shape:
            raise GraspNetError(
                f"{self.camera_dir(scene_id, camera) / 'label' / f'{ann_id:04d}.png'}: shape "
                f"{label.shape} differs from the depth image {depth.shape}"
            )
        from mofeas.data.registration import backproject, transform

        pts_cam, pix = backproject(depth, K, meta["factor_depth"])
        T = self.table_from_camera(scene_id, camera, ann_id)
        lab = label.reshape(-1)[pix]
        ids = np.where(lab > 0, lab - 1, -1).astype(np.int32)
        poses = {int(o): T @ P for o, P in zip(meta["object_ids"], meta["poses"])}
        return GraspNetFrame(scene_id, camera, ann_id, T, transform(pts_cam, T), ids, poses)

    def object_grasps(
        self, scene_id: int, camera: str, ann_id: int, friction_max: float = 0.4
    ) -> dict[int, np.ndarray]:
        """Per object id, its grasps as [G, 17] float32 in the table frame (``loadGrasp`` semantics)."""
        meta = self.meta(scene_id, camera, ann_id)
        T_table_cam = self.table_from_camera(scene_id, camera, ann_id)
        listed = self.object_id_list(scene_id)
        collisions = self.collision_labels(scene_id)
        coll_path = self.root / "collision_label" / f"scene_{scene_id:04d}" / "collision_labels.npz"
        meta_path = self.camera_dir(scene_id, camera) / "meta" / f"{ann_id:04d}.mat"
        if len(collisions) != len(meta["object_ids"]):
            raise GraspNetError(
                f"{coll_path}: {len(collisions)} arrays for the {len(meta['object_ids'])} objects of {meta_path}"
            )
        out = {}
        # arr_i belongs to the annotation's i-th object, as graspnetAPI's loadGrasp pairs them
        for i, (oid, P_cam) in enumerate(zip(meta["object_ids"], meta["poses"])):
            oid = int(oid)
            if oid not in listed:
                raise GraspNetError(
                    f"{self.camera_dir(scene_id, camera) / 'meta' / f'{ann_id:04d}.mat'}: object {oid} "
                    f"is not in object_id_list.txt {listed}"
                )
            points, offsets, friction = self.grasp_labels(oid)
            collision = collisions[i]
            if collision.shape != friction.shape:
                raise GraspNetError(
                    f"{coll_path}: arr_{i} has shape {collision.shape}, grasp labels "
                    f"of object {oid} (the annotation's object {i}) have {friction.shape}"
                )
            key = (scene_id, i, oid, float(friction_max))
            if key not in self._decoded:  # the same for every annotation of the scene: decode once
                if len(self._decoded) >= 32:
                    self._decoded.pop(next(iter(self._decoded)))
                self._decoded[key] = _decode_object_grasps(points, offsets, friction, collision, friction_max)
            R_obj, t_obj, width, depth, score = self._decoded[key]
            T_table_obj = T_table_cam @ P_cam
            R = T_table_obj[:3, :3] @ R_obj
            t = t_obj @ T_table_obj[:3, :3].T + T_table_obj[:3, 3]
            out[oid] = grasp_rule.pack_grasps(
                R, t, width, depth, score, np.full(len(score), oid), GRASP_HEIGHT_M
            )
        return out


@dataclasses.dataclass(frozen=True)
class GraspNetShardSettings:
    frames: int = 40  # annotations sampled per (scene, camera)
    frames_per_cloud: int = 3
    voxel_m: float = 0.005
    table_voxel_m: float = 0.015
    workspace_margin_m: float = 0.15
    register: bool = True
    friction_max: float = 0.4
    base_offset_x_m: float = 0.5


def sample_annotations(count: int, total: int = NUM_ANNOTATIONS) -> list[int]:
    """``count`` annotation ids spread evenly over the ``total`` views."""
    if not 0 < count <= total:
        raise ValueError(f"frames must be in [1, {total}], got {count}")
    return sorted(set(np.linspace(0, total - 1, count).round().astype(int).tolist()))


def build_scene_clouds(
    ds: GraspNetDataset,
    scene_id: int,
    camera: str,
    ann_ids: list[int],
    settings: GraspNetShardSettings = GraspNetShardSettings(),
    seed: int = 0,
    grasp_settings: grasp_mod.GraspSettings | None = None,
) -> list[shards.ShardScene]:
    """One ShardScene per annotation: frames registered (FPFH + RANSAC, point-to-plane ICP) from the calibrated
    poses onto the growing model, fused over ``frames_per_cloud`` consecutive annotations, cropped and
    voxel-downsampled; grasps visible in the cloud, up to 20 per object by voxel-FPS selection."""
    from scipy.spatial import cKDTree

    from mofeas.data import registration

    grasp_settings = grasp_settings or grasp_mod.GraspSettings()
    rng = np.random.default_rng(np.random.SeedSequence([seed, scene_id, CAMERAS.index(camera)]))
    reg = registration.RegistrationSettings(voxel_m=settings.voxel_m)
    frames = [ds.frame(scene_id, camera, a) for a in ann_ids]
    aligned, model = [], None
    for k, f in enumerate(frames):
        pts = f.points
        if settings.register and k > 0:
            correction = registration.register_frame(
                pts, model, f.T_table_cam[:3, 3], frames[0].T_table_cam[:3, 3], reg, rng
            )
            pts = registration.transform(pts, correction)
        aligned.append(pts)
        merged = pts if model is None else np.concatenate([model, pts])
        model, _ = registration.voxel_downsample(merged, np.zeros(len(merged), np.int32), settings.voxel_m)
    base = np.eye(4)
    base[0, 3] = -settings.base_offset_x_m
    out = []
    for k, f in enumerate(frames):
        sel = [(k + i) % len(frames) for i in range(min(settings.frames_per_cloud, len(frames)))]
        pts = np.concatenate([aligned[i] for i in sel])
        ids = np.concatenate([frames[i].object_ids for i in sel])
        obj_xy = pts[ids >= 0, :2]
        lo = obj_xy.min(axis=0) - settings.workspace_margin_m if len(obj_xy) else np.full(2, -0.5)
        hi = obj_xy.max(axis=0) + settings.workspace_margin_m if len(obj_xy) else np.full(2, 0.5)
        crop = (pts[:, 2] > -0.02) & (pts[:, 2] < 0.5) & (pts[:, :2] >= lo).all(1) & (pts[:, :2] <= hi).all(1)
        pts, ids = pts[crop], ids[crop]
        table = ids < 0
        tp, ti = registration.voxel_downsample(pts[table], ids[table], settings.table_voxel_m)
        op, oi = registration.voxel_downsample(pts[~table], ids[~table], settings.voxel_m)
        cloud, cids = np.concatenate([tp, op]).astype(np.float32), np.concatenate([ti, oi]).astype(np.int32)
        chosen = []
        for oid, arr in sorted(ds.object_grasps(scene_id, camera, f.ann_id, settings.friction_max).items()):
            mask = cids == oid
            if not len(arr) or not mask.any():
                continue
            g = grasp_rule.unpack_grasps(arr)
            d, _ = cKDTree(cloud[mask].astype(np.float64)).query(g.translation, distance_upper_bound=0.01)
            vis = np.flatnonzero(np.isfinite(d))
            if not len(vis):
                continue
            cands = grasp_mod.GraspCandidates(
                oid,
                g.rotation[vis],
                g.translation[vis],
                g.width[vis],
                g.depth[vis],
                g.score[vis],
                1.1 - g.score[vis],
                np.zeros((len(vis), 2, 3)),
            )
            chosen.append(arr[vis][grasp_mod.select_diverse(cands, grasp_settings)])
        grasps = np.concatenate(chosen) if chosen else np.zeros((0, 17), np.float32)
        out.append(
            shards.ShardScene(
                scene_id,
                camera,
                f.ann_id,
                cloud,
                cids,
                (cids >= 0).astype(np.uint8),
                base,
                [0.0, 0.0, 1.0, 0.0],
                grasps,
            )
        )
    return out


def write_scene_shard(
    root,
    scene_id: int,
    camera: str,
    out_dir,
    split: str,
    settings: GraspNetShardSettings = GraspNetShardSettings(),
    seed: int = 0,
    ann_ids: list[int] | None = None,
) -> pathlib.Path:
    """Writes ``<out>/<split>/graspnet_scene_NNNN_<camera>.h5`` unless it exists; returns its path.
    ``ann_ids``: exactly these annotations (default: ``settings.frames`` spread over the views)."""
    path = pathlib.Path(out_dir) / split / f"graspnet_scene_{scene_id:04d}_{camera}.h5"
    if path.exists():
        return path
    ds = GraspNetDataset(root)
    total = len(ds.camera_poses(scene_id, camera))
    if ann_ids is not None:
        bad = [a for a in ann_ids if not 0 <= a < total]
        if bad or not ann_ids:
            raise GraspNetError(
                f"{ds.camera_dir(scene_id, camera) / 'camera_poses.npy'}: annotation ids {bad or ann_ids} "
                f"outside [0, {total})"
            )
        chosen = sorted(set(ann_ids))
    else:
        chosen = sample_annotations(min(settings.frames, total), total)
    clouds = build_scene_clouds(ds, scene_id, camera, chosen, settings, seed)
    from mofeas import __version__

    return shards.write_shard(
        path,
        clouds,
        split=split,
        source="graspnet",
        generator=f"mofeas {__version__} graspnet "
        + (f"anns={','.join(map(str, chosen))}" if ann_ids is not None else f"frames={settings.frames}")
        + f" seed={seed}",
    )


def write_split_shards(
    root,
    scene_ids: Sequence[int],
    cameras: Sequence[str],
    out_dir,
    split: str,
    settings: GraspNetShardSettings = GraspNetShardSettings(),
    seed: int = 0,
    ann_ids: list[int] | None = None,
    progress: bool = True,
) -> list[pathlib.Path]:
    """:func:`write_scene_shard` for every scene of ``scene_ids`` and camera of ``cameras`` (one shard each,
    existing ones kept) into ``<out>/<split>/``; returns the shard paths."""
    ids = list(scene_ids)
    if progress:
        from tqdm import tqdm

        ids = tqdm(ids, desc=f"graspnet {split}", unit="scene")
    return [
        write_scene_shard(root, sid, cam, out_dir, split, settings, seed, ann_ids=ann_ids)
        for sid in ids
        for cam in cameras
    ]
