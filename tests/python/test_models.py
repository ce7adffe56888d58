# SPDX-License-Identifier: Apache-2.0
"""GraspFC preprocessing and model families: numpy references, serialization properties, shapes, sizes."""

from __future__ import annotations

import ast
import importlib
import itertools
import pathlib

import numpy as np
import pytest
import torch
from mofeas.models import PAPER_PARAMETERS, build_model, build_preprocessor, make_config
from mofeas.models import preprocess as pp
from mofeas.models.common import count_parameters
from mofeas.models.preprocess.module import collate
from mofeas.models.ptx import SerializedPooling, hilbert_encode, zorder_encode
from toys.data import random_rotation

# Small configurations: the same code as the paper-size models, fewer points / channels for 2-core CI.
from toys.models import TINY as SMALL


def toy_inputs(seed: int = 0, b: int = 4, n_table: int = 300, n_obj: int = 80):
    rng = np.random.default_rng(seed)
    table = np.c_[rng.uniform(0.3, 0.8, n_table), rng.uniform(-0.3, 0.3, n_table), np.zeros(n_table)]
    tc = np.array([0.55, rng.uniform(-0.1, 0.1), 0.04])
    tgt = tc + rng.uniform(-0.03, 0.03, (n_obj, 3))
    dis = tc + np.array([0.0, 0.1, 0.0]) + rng.uniform(-0.03, 0.03, (n_obj, 3))
    pts = np.r_[table, tgt, dis].astype(np.float32)
    seg = np.r_[np.zeros(n_table), np.ones(n_obj), 2 * np.ones(n_obj)].astype(np.int64)
    g = np.zeros((b, 17), np.float32)
    for i in range(b):
        g[i, 0] = rng.uniform(0.1, 1.1)
        g[i, 1] = rng.uniform(0.02, 0.08)
        g[i, 2] = 0.02
        g[i, 3] = rng.uniform(0.01, 0.04)
        g[i, 4:13] = random_rotation(rng).reshape(-1)
        g[i, 13:16] = tc + rng.uniform(-0.03, 0.03, 3)
        g[i, 16] = 7
    return torch.from_numpy(pts), torch.from_numpy(seg), torch.from_numpy(g)


# ---------------------------------------------------------------------------------------------------- preproc


def test_preprocess_names_have_one_home():
    """Every top-level name of the preprocess package's modules is defined in one module only, and the
    package's ``__init__`` defines nothing: it re-exports exactly the public names, as the same objects."""
    package = pathlib.Path(pp.__file__).parent
    homes: dict[str, list[str]] = {}
    for path in sorted(package.glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                names = [node.name]
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                names = [t.id for t in targets if isinstance(t, ast.Name)]
            else:
                continue
            for name in names:
                homes.setdefault(name, []).append(path.stem)
    assert homes.pop("__all__") == ["__init__"]
    assert {name: mods for name, mods in homes.items() if len(mods) > 1 or mods == ["__init__"]} == {}
    public = sorted(name for name in homes if not name.startswith("_"))
    assert len(public) > 40 and sorted(pp.__all__) == public
    for name in public:
        module = importlib.import_module(f"mofeas.models.preprocess.{homes[name][0]}")
        assert getattr(pp, name) is getattr(module, name), name


def test_scripted_copies_of_the_constants_behave_as_the_named_ones():
    """TorchScript reads no module globals, so the scripted functions carry literal copies of GRASP_WIDTH,
    SCENE_KEYS and the swept box; these checks probe their behaviour, not their source."""
    scripted = torch.jit.script(pp.validate_grasps)
    grasps = torch.zeros(2, pp.GRASP_WIDTH)
    grasps[:, 4:13] = torch.eye(3).reshape(-1)
    for fn in (pp.validate_grasps, scripted):
        fn(grasps)  # [B, GRASP_WIDTH] passes
        for width in (pp.GRASP_WIDTH - 1, pp.GRASP_WIDTH + 1):
            with pytest.raises((ValueError, torch.jit.Error), match="shape"):
                fn(torch.zeros(2, width))
    # encode_grasps passes on every scene key of SCENE_KEYS the scene has, and no other scene-level key
    pts, seg, g = toy_inputs(1)
    for family in ("nnet", "conv3d"):
        pre = build_preprocessor(family, make_config(family))
        scene = pre.encode_scene(pts, seg)
        scene["not_a_scene_key"] = torch.zeros(1)
        out = pre.encode_grasps(scene, g)
        assert {k for k in out if k in scene} == {k for k in pp.SCENE_KEYS if k in scene}, family
    assert {"grid", "grid_center"} <= set(
        build_preprocessor("conv3d", make_config("conv3d")).encode_scene(pts, seg)
    )
    assert pp.GRID_CHANNELS == 4 and pp.NUM_CLASSES == 3
    # the swept box: x in [depth - hand - standoff, depth], |y| <= half width, |z| <= half thickness
    depth = 0.03
    box = torch.zeros(1, pp.GRASP_WIDTH)
    box[0, 3] = depth
    lo_x = depth - pp.SWEPT_HAND_LENGTH_M - pp.SWEPT_STANDOFF_M
    e = 1e-4
    probes = {
        (depth - e, 0.0, 0.0): 1, (depth + e, 0.0, 0.0): 0,
        (lo_x + e, 0.0, 0.0): 1, (lo_x - e, 0.0, 0.0): 0,
        (0.0, pp.SWEPT_HALF_WIDTH_M - e, 0.0): 1, (0.0, pp.SWEPT_HALF_WIDTH_M + e, 0.0): 0,
        (0.0, 0.0, -pp.SWEPT_HALF_THICKNESS_M + e): 1, (0.0, 0.0, -pp.SWEPT_HALF_THICKNESS_M - e): 0,
    }  # fmt: skip
    local = torch.tensor([list(p) for p in probes], dtype=torch.float64).unsqueeze(0)
    got = pp.inside_swept_volume(local, box.double())[0].tolist()
    assert got == list(probes.values())


def test_pose_descriptor_layout_matches_numpy():
    pts, seg, g = toy_inputs(1)
    c = pp.target_centroid(pts, seg)
    d = pp.pose_descriptor(g, c).numpy()
    gn = g.numpy()
    r = gn[:, 4:13].reshape(-1, 3, 3)
    np.testing.assert_allclose(c.numpy(), pts.numpy()[seg.numpy() == 1].mean(0), atol=1e-6)
    np.testing.assert_allclose(d[:, 0:3], r[:, :, 0], atol=1e-7)
    np.testing.assert_allclose(d[:, 3:6], r[:, :, 1], atol=1e-7)
    np.testing.assert_allclose(d[:, 6:9], gn[:, 13:16])
    np.testing.assert_allclose(d[:, 9], gn[:, 1])
    np.testing.assert_allclose(np.linalg.norm(d[:, 10:13], axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(d[:, 13:16], np.broadcast_to(c.numpy(), (4, 3)), atol=1e-7)
    np.testing.assert_allclose(d[:, 16], gn[:, 0])
    assert d.shape == (4, pp.POSE_DIM)


def numpy_fps(p: np.ndarray, k: int) -> list[int]:
    chosen = [0]
    dist = np.full(len(p), np.inf)
    for _ in range(k - 1):
        dist = np.minimum(dist, ((p - p[chosen[-1]]) ** 2).sum(1))
        chosen.append(int(np.argmax(dist)))
    return chosen


def test_fps_matches_reference_and_prefix_property():
    pts, _, _ = toy_inputs(2)
    idx = pp.farthest_point_sample(pts, 64).numpy()
    assert idx.tolist() == numpy_fps(pts.numpy().astype(np.float32), 64)
    assert len(set(idx.tolist())) == 64
    assert pp.farthest_point_sample(pts, 16).tolist() == idx[:16].tolist()
    assert torch.equal(pp.farthest_point_sample(pts, 64), pp.farthest_point_sample(pts, 64))


def test_fps_fewer_points_than_requested_repeats_cyclically():
    pts = torch.rand(5, 3)
    idx = pp.farthest_point_sample(pts, 12)
    assert idx.shape == (12,) and sorted(idx[:5].tolist()) == [0, 1, 2, 3, 4]
    assert idx[5:10].tolist() == idx[:5].tolist()


def test_local_crop_is_grasp_frame_ball():
    pts, seg, g = toy_inputs(3, b=2)
    feats, mask = pp.local_crop(pts, seg, g, 32, 0.12)
    assert feats.shape == (2, 32, 6) and mask.shape == (2, 32)
    r = g[:, 4:13].reshape(-1, 3, 3).numpy()
    t = g[:, 13:16].numpy()
    for b in range(2):
        local = (pts.numpy() - t[b]) @ r[b]  # R^T (p - t), rows
        d = np.linalg.norm(local, axis=1)
        near = np.argsort(d, kind="stable")[:32]
        expect = local[near] / 0.12
        inside = d[near] <= 0.12
        np.testing.assert_array_equal(mask[b].numpy(), inside)
        np.testing.assert_allclose(feats[b, inside, :3].numpy(), expect[inside], atol=1e-5)
        np.testing.assert_array_equal(feats[b, inside, 3:].argmax(1).numpy(), seg.numpy()[near][inside])
        assert (feats[b, ~inside] == 0).all()


def test_occupancy_grid_matches_numpy_voxelisation():
    pts, seg, _ = toy_inputs(4)
    center = pp.target_centroid(pts, seg)
    grid = pp.occupancy_grid(pts, seg, center, 64, 0.01).numpy()
    origin = center.numpy() - 0.32
    ijk = np.floor((pts.numpy() - origin) / 0.01).astype(int)
    ok = ((ijk >= 0) & (ijk < 64)).all(1)
    occ = np.zeros((64, 64, 64), bool)
    occ[tuple(ijk[ok].T)] = True
    np.testing.assert_array_equal(grid[0] > 0, occ)
    for label in range(3):
        sel = ok & (seg.numpy() == label)
        ch = np.zeros((64, 64, 64), bool)
        ch[tuple(ijk[sel].T)] = True
        np.testing.assert_array_equal(grid[1 + label] > 0, ch)


def test_rotated_crop_matches_numpy():
    pts, seg, g = toy_inputs(5, b=3)
    crop = pp.rotated_crop(pts, seg, g, 24, 0.08).numpy()
    assert crop.shape == (3, 4, 24, 24, 24)
    r = g[:, 4:13].reshape(-1, 3, 3).numpy()
    for b in range(3):
        local = (pts.numpy() - g[b, 13:16].numpy()) @ r[b]
        ijk = np.floor((local + 0.04) / (0.08 / 24)).astype(int)
        ok = ((ijk >= 0) & (ijk < 24)).all(1)
        occ = np.zeros((24, 24, 24), bool)
        occ[tuple(ijk[ok].T)] = True
        np.testing.assert_array_equal(crop[b, 0] > 0, occ)
        assert ok.any()


def test_swept_volume_marks_the_approach_corridor():
    _, _, g = toy_inputs(6, b=2)
    center = g[0, 13:16].clone()
    sw = pp.swept_volume_grid(g, center, 32, 0.01)
    assert sw.shape == (2, 1, 32, 32, 32)
    r = g[:, 4:13].reshape(-1, 3, 3)
    # A point 5 cm back along the approach from the grasp point is inside; 5 cm forward past the tips is not.
    back = g[:, 13:16] - 0.05 * r[:, :, 0]
    front = g[:, 13:16] + (g[:, 3:4] + 0.05) * r[:, :, 0]
    flags = pp.swept_volume_points(torch.cat([back[:1], front[:1]]), g[:1])
    assert flags.tolist() == [[1.0, 0.0]]
    # Volume of the box vs number of marked voxels (only where it lies within the grid): an upper bound.
    box = (
        (pp.SWEPT_HAND_LENGTH_M + pp.SWEPT_STANDOFF_M) * 4 * pp.SWEPT_HALF_WIDTH_M * pp.SWEPT_HALF_THICKNESS_M
    )
    assert 0 < float(sw[0].sum()) * 1e-6 <= box * 1.2


def test_canonicalisation_makes_yaw_irrelevant():
    from mofeas.models.augment import rotate_yaw

    pts, seg, g = toy_inputs(7)
    pre = pp.Preprocessor(num_points=64, crop_points=16, canonicalize=True)
    a = pre(pts, seg, g)
    p2, g2 = rotate_yaw(pts, g, 1.3)
    b = pre(p2, seg, g2)
    np.testing.assert_allclose(a["pose"].numpy(), b["pose"].numpy(), atol=1e-5)
    np.testing.assert_allclose(a["crop_feat"].numpy(), b["crop_feat"].numpy(), atol=1e-4)
    c = pre(pts, seg, g)["centroid"][0]
    assert abs(float(c[1])) < 1e-6 and float(c[0]) > 0
    plain = pp.Preprocessor(num_points=64)
    assert not torch.allclose(plain(pts, seg, g)["pose"], plain(p2, seg, g2)["pose"], atol=1e-3)


# ------------------------------------------------------------------------------------------------- serializat


def test_zorder_matches_bit_interleaving_reference():
    cells = torch.tensor(list(itertools.product(range(8), repeat=3)))
    code = zorder_encode(cells, 3)

    def ref(x, y, z):
        return sum(
            (((x >> b) & 1) << (3 * b + 2)) | (((y >> b) & 1) << (3 * b + 1)) | (((z >> b) & 1) << (3 * b))
            for b in range(3)
        )

    assert code.tolist() == [ref(*c) for c in cells.tolist()]
    assert sorted(code.tolist()) == list(range(512))  # a bijection on the cube
    assert torch.equal(
        code >> 3, zorder_encode(cells >> 1, 2)
    )  # parent cell = code >> 3 (pooling relies on it)


@pytest.mark.parametrize("bits", [1, 2, 3])
def test_hilbert_is_a_continuous_bijection(bits):
    side = 1 << bits
    cells = torch.tensor(list(itertools.product(range(side), repeat=3)))
    code = hilbert_encode(cells, bits)
    assert sorted(code.tolist()) == list(range(side**3))
    path = cells[torch.argsort(code)]
    steps = (path[1:] - path[:-1]).abs().sum(1)
    assert (steps == 1).all()  # consecutive Hilbert indices are face neighbours


def test_serialized_pooling_merges_parent_cells():
    rng = np.random.default_rng(0)
    grid = torch.from_numpy(rng.integers(0, 16, (2, 50, 3)))
    valid = torch.ones(2, 50, dtype=torch.bool)
    valid[1, 40:] = False
    x = torch.randn(2, 50, 8)
    xyz = grid.float() * 0.02
    pool = SerializedPooling(8, 8, 10)
    new_x, new_xyz, new_grid, new_valid, _ = pool(x, xyz, grid, valid, torch.zeros(2, 50))
    for s in range(2):
        parents = {tuple(c) for c in (grid[s][valid[s]] >> 1).tolist()}
        assert int(new_valid[s].sum()) == len(parents)
        got = {tuple(c) for c in new_grid[s][new_valid[s] > 0].tolist()}
        assert got == parents
        # Pooled position = mean of the member positions.
        for c in list(parents)[:5]:
            members = (grid[s] >> 1 == torch.tensor(c)).all(1) & valid[s]
            row = ((new_grid[s] == torch.tensor(c)).all(1) & (new_valid[s] > 0)).nonzero()[0, 0]
            np.testing.assert_allclose(new_xyz[s, row].numpy(), xyz[s][members].mean(0).numpy(), atol=1e-6)


# --------------------------------------------------------------------------------------------------------- mo


@pytest.mark.parametrize("family", ["nnet", "conv3d", "ptx"])
def test_parameter_count_within_15_percent_of_paper(family):
    n = count_parameters(build_model(family, make_config(family)))
    assert abs(n - PAPER_PARAMETERS[family]) / PAPER_PARAMETERS[family] < 0.15, n


@pytest.mark.parametrize(
    "family,overrides,paper",
    [
        ("nnet", {"use_global": False}, 0.42e6),
        ("nnet", {"use_local": False}, 1.41e6),
        ("conv3d", {"use_crop": False}, 9.5e6),
        ("conv3d", {"pooling": "global"}, 9.7e6),
    ],
)
def test_ablation_variant_sizes(family, overrides, paper):
    n = count_parameters(build_model(family, make_config(family, overrides)))
    assert abs(n - paper) / paper < 0.15, n


@pytest.mark.parametrize("family", ["nnet", "conv3d", "ptx"])
def test_one_scene_many_grasps_equals_per_grasp_batch(family):
    torch.manual_seed(0)
    cfg = make_config(family, SMALL[family])
    model = build_model(family, cfg).eval()
    pre = build_preprocessor(family, cfg)
    pts, seg, g = toy_inputs(8, b=5)
    one = pre(pts, seg, g)
    one["scene_index"] = torch.zeros(5, dtype=torch.long)
    with torch.no_grad():
        a = model(one)
        b = model(collate([pre(pts, seg, g[i : i + 1]) for i in range(5)]))
    assert a.shape == (5,) and torch.isfinite(a).all()
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize(
    "family,overrides",
    [
        ("nnet", {"use_local": False}),
        ("nnet", {"use_global": False}),
        ("conv3d", {"swept": True}),
        ("conv3d", {"pooling": "global", "use_crop": False}),
        ("ptx", {"swept": True}),
        ("ptx", {"registers": 0, "target_bias": False}),
    ],
)
def test_variants_run_and_script(family, overrides):
    from mofeas.models.export import ExportedGraspFC, quiet_jit

    cfg = make_config(family, {**SMALL[family], **overrides})
    module = ExportedGraspFC(build_preprocessor(family, cfg), build_model(family, cfg).eval(), 0.0).eval()
    pts, seg, g = toy_inputs(9, b=3)
    with quiet_jit():
        scripted = torch.jit.script(module)
    with torch.no_grad():
        torch.testing.assert_close(scripted(pts, seg, g), module(pts, seg, g), atol=1e-5, rtol=1e-5)


def test_ptx_shuffles_orders_only_in_training():
    cfg = make_config("ptx", SMALL["ptx"])
    torch.manual_seed(0)
    model = build_model("ptx", cfg)
    pre = build_preprocessor("ptx", cfg)
    pts, seg, g = toy_inputs(10, b=2)
    batch = pre(pts, seg, g)
    batch["scene_index"] = torch.zeros(2, dtype=torch.long)
    model.eval()
    with torch.no_grad():
        assert torch.equal(model(batch), model(batch))
        model.train()
        outs = set()
        for seed in range(6):
            torch.manual_seed(seed)
            outs.add(tuple(round(v, 6) for v in model(batch).tolist()))
    assert len(outs) > 1  # different order assignments change the output


def test_unknown_family_and_field_are_rejected():
    with pytest.raises(ValueError, match="unknown model family"):
        make_config("mlp")
    with pytest.raises(ValueError, match="no field 'width_mult'"):
        make_config("nnet", {"width_mult": 2})


@pytest.mark.parametrize(
    "family,overrides", [("nnet", {}), ("conv3d", {"swept": True}), ("ptx", {"swept": True})]
)
def test_bf16_autocast_forward_and_backward(family, overrides):
    # CPU autocast stands in for the CUDA bf16 training path: dtypes must stay consistent through the
    # scatter/index_put/grid_sample/attention-mask code.
    cfg = make_config(family, {**SMALL[family], **overrides})
    model = build_model(family, cfg)
    pre = build_preprocessor(family, cfg)
    pts, seg, g = toy_inputs(11, b=3)
    batch = collate([pre(pts, seg, g[i : i + 1]) for i in range(3)])
    # oneDNN's CPU bf16 Conv3d weight gradient sporadically returns a block of NaNs (levels.3.1.0.weight,
    # 128 entries; 2 of 60 initialisations, not reproducible run to run; none of 60 with oneDNN off), so the
    # CPU stand-in runs PyTorch's own kernels. CUDA training uses cuDNN; CPU training runs in float32.
    onednn = torch.backends.mkldnn.enabled
    torch.backends.mkldnn.enabled = False
    try:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out = model(batch)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(
            out.float(), torch.tensor([1.0, 0.0, 1.0])
        )
        loss.backward()
    finally:
        torch.backends.mkldnn.enabled = onednn
    assert out.shape == (3,) and torch.isfinite(out.float()).all()
    assert all(p.grad is None or torch.isfinite(p.grad).all() for p in model.parameters())


def test_trilinear_query_hits_the_voxel_of_the_grasp_point():
    from mofeas.models.conv3d import trilinear_query

    size, res = 16, 0.01
    center = torch.tensor([0.5, 0.0, 0.1])
    vol = torch.zeros(2, 1, size, size, size)
    vol[0, 0, 3, 9, 12] = 1.0  # voxel (i, j, k) = (x, y, z) cell of scene 0
    vol[1, 0, 5, 5, 5] = 2.0
    origin = center - 0.5 * size * res
    points = torch.stack(
        [origin + (torch.tensor([3, 9, 12]) + 0.5) * res, origin + (torch.tensor([5, 5, 5]) + 0.5) * res]
    )
    q = ((points - center) / (0.5 * size * res)).flip(1).reshape(-1, 1, 1, 1, 3)
    out = trilinear_query(vol, q, torch.tensor([0, 1]))
    torch.testing.assert_close(out[:, 0], torch.tensor([1.0, 2.0]))
    # Both grasps on scene 0 (the shared-scene path used at inference): second one sees an empty voxel.
    out1 = trilinear_query(vol[:1], q, torch.tensor([0, 0]))
    torch.testing.assert_close(out1[:, 0], torch.tensor([1.0, 0.0]))
    # Halfway between two voxel centres along x: trilinear interpolation gives the mean.
    mid = (
        ((points[:1] + torch.tensor([0.5 * res, 0, 0]) - center) / (0.5 * size * res))
        .flip(1)
        .reshape(1, 1, 1, 1, 3)
    )
    torch.testing.assert_close(trilinear_query(vol[:1], mid, torch.tensor([0]))[0, 0], torch.tensor(0.5))


def reference_patch_attention(attn, x, valid, order, patch):
    """Loop-based reference: softmax attention among the valid tokens of each patch of the sorted sequence."""
    s, m, c = x.shape
    h = attn.heads
    d = c // h
    out = torch.zeros_like(x)
    for si in range(s):
        seq = order[si].tolist()
        for start in range(0, m, patch):
            members = [t for t in seq[start : start + patch] if bool(valid[si, t])]
            if not members:
                continue
            qkv = attn.qkv(x[si, members]).reshape(len(members), 3, h, d)
            q, k, v = qkv[:, 0].transpose(0, 1), qkv[:, 1].transpose(0, 1), qkv[:, 2].transpose(0, 1)
            w = torch.softmax(q @ k.transpose(1, 2) / d**0.5, dim=-1)
            o = (w @ v).transpose(0, 1).reshape(len(members), c)
            out[si, members] = attn.proj(o)
    return out


@pytest.mark.parametrize("patch", [4, 8, 64])
def test_patch_attention_matches_loop_reference(patch):
    from mofeas.models.ptx import SerializedAttention

    torch.manual_seed(0)
    attn = SerializedAttention(8, 2, patch)
    x = torch.randn(2, 21, 8)
    valid = torch.ones(2, 21, dtype=torch.bool)
    valid[1, 15:] = False
    codes = torch.randint(0, 1000, (2, 21))
    codes[~valid] = 1 << 62  # padding sorts last, as in serialize()
    order = torch.argsort(codes, dim=1, stable=True)
    inverse = torch.argsort(order, dim=1)
    with torch.no_grad():
        got = attn(x, valid, order, inverse)
        ref = reference_patch_attention(attn, x, valid, order, min(patch, 21))
    torch.testing.assert_close(got[valid], ref[valid], atol=1e-5, rtol=1e-5)


def test_window_neighbors_are_consecutive_in_order():
    from mofeas.models.ptx import window_neighbors

    order = torch.tensor([[3, 0, 4, 1, 2, 5]])
    inverse = torch.argsort(order, dim=1)
    valid = torch.tensor([[True, True, True, True, True, False]])  # token 5 is padding (sorted last)
    nb = window_neighbors(order, inverse, valid, 4)
    # token 4 has rank 2: ranks 0..3 -> tokens 3, 0, 4, 1; token 3 (rank 0) clamps at the start.
    assert nb[0, 4].tolist() == [3, 0, 4, 1]
    assert nb[0, 3].tolist() == [3, 3, 3, 0]
    assert nb[0, 2].tolist() == [4, 1, 2, 2]  # rank 4 is the last valid one: clamped there, never padding
