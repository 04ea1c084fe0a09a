"""Height bitmaps in the tabletop frame, the crop around the container and the resize."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError
from pipeline.params import validate
from stages.depth.bitmap import BitmapParams, Crop, crop_around, cut, height_map, intensity, intensity_from_mm, resize
from stages.depth.camera import Intrinsics, pixel_rays
from stages.depth.viewpoint import look_from

INTR = Intrinsics()


def table_scene():
    """Depth (m) of the table (z = 0) with a 0.3 m high block, seen obliquely; the camera pose."""
    pose = look_from(np.array([0.0, 0.0, 0.1]), 1.2, 60.0, 20.0)
    rays = pixel_rays(INTR).astype(np.float64) @ pose.rotation.T  # world directions, unit camera z
    depth = -pose.position[2] / rays[..., 2]  # rays reaching z = 0
    block = np.zeros(INTR.shape, bool)
    block[200:280, 280:360] = True
    depth[block] = (0.3 - pose.position[2]) / rays[block][:, 2]  # the block's top at z = 0.3
    return depth.astype(np.float32), block, pose


def test_heights_are_world_z():
    depth, block, pose = table_scene()
    camera_to_world = np.linalg.inv(pose.world_to_camera())
    heights = height_map(depth, camera_to_world, INTR.fx, INTR.fy, INTR.cx, INTR.cy)
    assert np.allclose(heights[~block], 0.0, atol=1e-5) and np.allclose(heights[block], 0.3, atol=1e-5)
    window = height_map(depth[200:240, 300:400], camera_to_world, INTR.fx, INTR.fy, INTR.cx, INTR.cy, (300, 200))
    assert np.allclose(window, heights[200:240, 300:400])


def test_intensity_maps_the_height_range_to_the_bit_depth():
    params = BitmapParams(bit_depth=8, z_range_m=(0.0, 0.6))
    heights = np.array([[-0.1, 0.0, 0.3, 0.6, 0.9, np.nan]], dtype=np.float32)
    assert intensity(heights, params).tolist() == [[0, 0, 128, 255, 255, 0]]
    wide = intensity(heights, BitmapParams(bit_depth=12, z_range_m=(0.0, 0.6)))
    assert wide.dtype == np.uint16 and wide.tolist() == [[0, 0, 2048, 4095, 4095, 0]]


def test_intensity_from_millimetres_matches_the_two_step_path():
    depth, _, pose = table_scene()
    depth[::7, ::5] = np.nan
    depth_mm = np.where(np.isfinite(depth), np.rint(depth * 1000), 0).astype(np.uint16)
    camera_to_world = np.linalg.inv(pose.world_to_camera())
    params = BitmapParams()
    metres = np.where(depth_mm > 0, depth_mm / 1000.0, np.nan).astype(np.float32)
    two_step = intensity(height_map(metres, camera_to_world, INTR.fx, INTR.fy, INTR.cx, INTR.cy), params)
    fused = intensity_from_mm(depth_mm, camera_to_world, INTR.fx, INTR.fy, INTR.cx, INTR.cy, (0, 0), params)
    assert np.abs(fused.astype(int) - two_step).max() <= 1 and (fused != two_step).mean() < 1e-3
    assert np.all(fused[depth_mm == 0] == 0)


def test_crop_is_centred_square_with_margin_and_pads_outside_the_image():
    params = BitmapParams(crop_margin=0.25, output_px=(128, 128))
    crop = crop_around((100.0, 50.0, 300.0, 150.0), params)
    assert (crop.width, crop.height) == (300, 300)  # larger side 200 px * 1.5
    assert (crop.u + crop.width / 2, crop.v + crop.height / 2) == (200.0, 100.0)
    image = np.arange(480 * 640, dtype=np.int64).reshape(480, 640) % 251 + 1
    out = cut(image, crop)
    assert out.shape == (300, 300)
    assert np.all(out[: -crop.v] == 0) and np.array_equal(out[-crop.v:], image[: crop.v + 300, crop.u: crop.u + 300])
    wide = crop_around((100.0, 50.0, 300.0, 150.0), BitmapParams(crop_margin=0.0, output_px=(64, 128)))
    assert (wide.width, wide.height) == (200, 100)  # the output's aspect ratio
    assert cut(image, Crop(700, 500, 10, 10)).sum() == 0  # entirely outside


def test_resize_to_the_network_input():
    params = BitmapParams(output_px=(128, 96))
    image = np.full((300, 200), 7, np.uint8)
    assert resize(image, params).shape == (128, 96)
    labels = np.zeros((300, 200), np.uint8)
    labels[:, 100:] = 5
    small = resize(labels, params, labels=True)
    assert set(np.unique(small)) == {0, 5}  # nearest neighbour: no mixed classes


def test_bad_bitmap_params():
    with pytest.raises(ConfigError, match="z_range_m"):
        validate(BitmapParams, {"z_range_m": [0.5, 0.5]})
    with pytest.raises(ConfigError, match="bit_depth"):
        validate(BitmapParams, {"bit_depth": 20})
    with pytest.raises(ConfigError, match="output_px"):
        validate(BitmapParams, {"output_px": [4, 128]})
