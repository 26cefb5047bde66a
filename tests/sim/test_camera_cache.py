"""The camera's precomputed and incremental structures give exactly what the plain formulas do."""

import dataclasses

import cv2
import numpy as np
import pytest
from scipy.ndimage import maximum_filter, minimum_filter

from pinsa.config import DepthNoise, StationConfig
from pinsa.sim.camera import (
    SimCamera,
    apply_noise,
    backproject,
    depth_edges,
    ir_image,
    noise_sigma_m,
    pixel_rays,
)
from pinsa.sim.station import build_sim_station
from pinsa.station.layout import intrinsics_of

PRESSES = ((0.0, 0.0, 0.0), (0.03, 0.01, 0.8), (-0.03, -0.02, -0.5), (0.0, 0.04, 1.6))


def plain_noise(noise, depth_m, rng):
    """The noise model of ``pinsa.sim.camera``'s docstring, written plainly on whole frames."""
    z = np.asarray(depth_m, dtype=float)
    in_range = (z >= noise.min_range_m) & (z <= noise.max_range_m)
    near = minimum_filter(np.where(in_range, z, np.inf), size=3, mode="nearest")
    far = maximum_filter(np.where(in_range, z, -np.inf), size=3, mode="nearest")
    edge = in_range & np.isfinite(near) & np.isfinite(far) & (far - near > noise.edge_threshold_m)
    edge_idx = np.flatnonzero(edge)
    total = np.zeros_like(z)
    count = np.zeros(z.shape, dtype=np.int32)
    for _ in range(noise.average_frames):
        zk = z + noise_sigma_m(noise, z) * rng.standard_normal(z.shape)
        if noise.flying_pixel_fraction > 0 and len(edge_idx):
            fly = edge_idx[rng.random(len(edge_idx)) < noise.flying_pixel_fraction]
            mix = rng.random(len(fly))
            zk.flat[fly] = near.flat[fly] + mix * (far.flat[fly] - near.flat[fly])
        if noise.quantize_m > 0:
            zk = np.round(zk / noise.quantize_m) * noise.quantize_m
        ok = (zk >= noise.min_range_m) & (zk <= noise.max_range_m) & in_range
        if noise.invalid_fraction > 0:
            ok &= rng.random(z.shape) >= noise.invalid_fraction
        total += np.where(ok, zk, 0.0)
        count += ok
    return np.where(count > 0, total / np.maximum(count, 1), 0.0).astype(np.float32)


def synthetic_depth(dtype=np.float32):
    """A slanted floor with a box on it, a hole out of range and a strip too near."""
    z = np.linspace(0.8, 1.3, 120 * 90).reshape(90, 120)
    z[30:60, 40:80] -= 0.1
    z[:5, :] = 0.2
    z[70:80, 100:] = 0.0
    return z.astype(dtype)


def assert_same_edges(a, b):
    np.testing.assert_array_equal(a.in_range, b.in_range)
    np.testing.assert_array_equal(a.index, b.index)
    np.testing.assert_array_equal(a.near_m.view(np.uint64), b.near_m.view(np.uint64))
    np.testing.assert_array_equal(a.far_m.view(np.uint64), b.far_m.view(np.uint64))


def bits(a):
    return np.ascontiguousarray(a).view(f"u{a.itemsize}")


# ---- the noise model -------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize(
    "noise",
    [
        DepthNoise(),
        DepthNoise(average_frames=3, flying_pixel_fraction=1.0, edge_threshold_m=0.01),
        DepthNoise(quantize_m=0.0, invalid_fraction=0.0, min_range_m=0.0),
        DepthNoise.none(),
    ],
    ids=["default", "averaged", "unquantised", "none"],
)
def test_noise_is_the_plain_formula_bit_for_bit(noise, dtype):
    z = synthetic_depth(dtype)
    for edges in (None, depth_edges(noise, z)):
        a, b = np.random.default_rng(5), np.random.default_rng(5)
        np.testing.assert_array_equal(
            bits(apply_noise(noise, z, a, edges)), bits(plain_noise(noise, z, b))
        )
        assert a.random() == b.random()  # the same draws, in the same order


def test_edges_from_a_previous_image_equal_fresh_ones():
    noise = DepthNoise(edge_threshold_m=0.01)
    z = synthetic_depth()
    first = depth_edges(noise, z)
    assert len(first.index) > 100 and np.all(np.diff(first.index) > 0)
    assert depth_edges(noise, z.copy(), first) is first  # nothing changed: nothing to redo
    for box in [
        (slice(35, 50), slice(45, 60)),  # inside the box: edges vanish there
        (slice(0, 3), slice(0, 7)),  # at the image's corner
        (slice(85, 90), slice(110, 120)),  # the opposite one
        (slice(20, 21), slice(0, 120)),  # a whole row
    ]:
        changed = z.copy()
        changed[box] += np.float32(0.05)
        assert_same_edges(depth_edges(noise, changed, first), depth_edges(noise, changed))
    # other settings, or another size: found afresh
    other = dataclasses.replace(noise, edge_threshold_m=0.2)
    assert_same_edges(depth_edges(other, z, first), depth_edges(other, z))
    assert depth_edges(noise, z[:50], first).in_range.shape == (50, 120)


def test_edges_compare_bit_for_bit():
    noise = DepthNoise(min_range_m=0.0)
    z = synthetic_depth()
    first = depth_edges(noise, z)
    flipped = z.copy()
    flipped[75, 110] = -0.0  # equal to the 0.0 it replaces, but not the same bits
    assert depth_edges(noise, flipped, first) is not first


# ---- IR image and cloud ----------------------------------------------------------------------


@pytest.mark.parametrize("sigma", [0.0, 1.5, 40.0])
def test_ir_image_is_the_plain_formula(sigma):
    rgb = np.random.default_rng(0).integers(0, 256, (40, 50, 3), dtype=np.uint8)
    a, b = np.random.default_rng(1), np.random.default_rng(1)
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float64)
    if sigma > 0:
        grey += sigma * b.standard_normal(grey.shape)
    expected = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(ir_image(rgb, sigma, a), expected)
    assert a.random() == b.random()


def test_pixel_rays_are_the_pinhole_and_cached():
    K = intrinsics_of(StationConfig().camera)
    u, v = pixel_rays(K)
    assert pixel_rays(K)[0] is u
    np.testing.assert_array_equal(u, (np.arange(K.width, dtype=np.float64) - K.cx) / K.fx)
    np.testing.assert_array_equal(v[:, 0], (np.arange(K.height, dtype=np.float64) - K.cy) / K.fy)
    assert not u.flags.writeable and not v.flags.writeable


def test_backprojection_rounds_once_to_float32():
    K = intrinsics_of(StationConfig().camera)
    depth = np.random.default_rng(2).uniform(0.5, 2.0, (K.height, K.width)).astype(np.float32)
    z = depth.astype(np.float64)
    u = (np.arange(K.width) - K.cx) / K.fx
    v = (np.arange(K.height) - K.cy) / K.fy
    expected = np.stack([u[None, :] * z, v[:, None] * z, z], axis=-1).astype(np.float32)
    np.testing.assert_array_equal(bits(backproject(depth, K)), bits(expected))


# ---- in the camera ---------------------------------------------------------------------------


@pytest.mark.parametrize("renderer", ["fast", "mujoco"])
def test_a_frame_after_another_equals_a_first_frame(need_gl, renderer):
    # the camera keeps the last frame's edges; on a pressed dough they are redone only around
    # the dough, and the frame must be the one a fresh camera makes
    cfg = StationConfig()
    cfg = cfg.replace(camera=dataclasses.replace(cfg.camera, renderer=renderer))
    st = build_sim_station(cfg, np.random.default_rng(4))
    with st.camera as cam:
        cam.capture()
        assert cam._edges is not None
        for x, y, yaw in PRESSES:
            st.truth.press((x, y), yaw)
        st.scene.write_heights(st.truth.h_m)
        state = cam.rng.bit_generator.state
        after = cam.capture()
        fresh = type(cam)(st.scene, cfg.camera, cfg.noise, st.clock, np.random.default_rng())
        fresh.rng.bit_generator.state = state
        assert isinstance(fresh, SimCamera)
        with fresh:
            first = fresh.capture()
    for a, b in ((after.depth_m, first.depth_m), (after.points_m, first.points_m)):
        np.testing.assert_array_equal(bits(a), bits(b))
    np.testing.assert_array_equal(after.image, first.image)
