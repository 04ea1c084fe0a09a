"""The Embree ray caster against MuJoCo's: the same hits on boxes and YCB meshes, MuJoCo kept for curved primitives."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.runner import episode_rng
from stages.depth.camera import Intrinsics
from stages.depth.raycast import geom_labels, raycast
from stages.depth.triangle_caster import TriangleCaster, triangulable
from stages.depth.viewpoint import ViewpointParams, sample_viewpoint
from stages.tasks.clutter import task as cp
from stages.tasks.physics import PhysicsParams
from tests.conftest import REPO
from tests.depth.test_raycast import DOWN, INTR, OBLIQUE_BOXES, OBLIQUE_POSE, scene


def _agreement(a, b) -> float:
    """Share of pixels with the same mask and the same depth to 10 um (both empty counts)."""
    same = (a.mask == b.mask) & np.isclose(a.depth_m, b.depth_m, rtol=0, atol=1e-5, equal_nan=True)
    return float(same.mean())


@pytest.mark.parametrize("step", [1, 3])
def test_boxes_cast_as_triangles_match_mj_multiray(step):
    model, data = scene(OBLIQUE_BOXES)
    pose = OBLIQUE_POSE
    embree = raycast(model, data, pose, Intrinsics(), step_px=step, backend="embree")
    mj = raycast(model, data, pose, Intrinsics(), step_px=step, backend="mujoco")
    assert _agreement(embree, mj) > 0.99995  # a pixel or two exactly on an edge may go either way
    assert len(np.unique(mj.mask)) == 7  # ground, container, five boxes: the view holds them all


def test_ycb_clutter_meshes_cast_as_triangles_match_mj_multiray():
    """Real clutter scenes (bin and YCB meshes, box primitives): the same geom at each pixel, depths within 10 um."""
    p = cp.ClutterPlacementParams(assets_dir=str(REPO / "assets" / "ycb"), episodes=10)
    physics = PhysicsParams()
    intr = Intrinsics(width=320, height=240, fx=290.0, fy=290.0)
    for i in range(3):
        result = cp.simulate_clutter_episode(p, physics, i, episode_rng(0, "clutter_placement", i))
        episode = result.episode
        model, data = cp.final_scene(episode, result.objects, physics)
        assert any(model.geom_type == mujoco.mjtGeom.mjGEOM_MESH) and triangulable(model)
        centre = np.array([episode["container_x_m"], episode["container_y_m"], episode["container_height_m"] / 2])
        vp = ViewpointParams(distance_m=(0.7, 1.0), elevation_deg=(60.0, 88.0))
        view = sample_viewpoint(vp, centre, episode["container_yaw_rad"], episode_rng(1, "view", i))
        labels = geom_labels(model)
        embree = raycast(model, data, view.pose, intr, labels=labels, backend="embree")
        mj = raycast(model, data, view.pose, intr, labels=labels, backend="mujoco")
        assert _agreement(embree, mj) > 0.9999, i
        assert len(np.unique(mj.mask)) >= 4  # ground, bin, bottle or clutter


def test_geoms_invisible_to_mj_ray_are_invisible_to_embree():
    model, data = scene('<body name="o1" pos="0 0 1"><geom name="o1/glass" type="box" size="0.3 0.3 0.01" rgba="1 1 1 0"/></body>')
    embree = raycast(model, data, DOWN, INTR, backend="embree")
    assert embree.depth_m[int(INTR.cy), int(INTR.cx)] == pytest.approx(1.6, abs=1e-6)  # through the pane, onto o0
    assert _agreement(embree, raycast(model, data, DOWN, INTR, backend="mujoco")) == 1.0


def test_a_scene_with_a_curved_primitive_is_cast_by_mujoco():
    model, data = scene('<body name="o1" pos="0.5 -0.5 0.1"><geom name="o1/can" type="cylinder" size="0.1 0.1"/></body>')
    assert not triangulable(model)
    embree = raycast(model, data, DOWN, INTR, step_px=3, backend="embree")
    mj = raycast(model, data, DOWN, INTR, step_px=3, backend="mujoco")
    np.testing.assert_array_equal(embree.depth_m, mj.depth_m)
    np.testing.assert_array_equal(embree.mask, mj.mask)


def test_triangle_hits_are_depths_along_the_optical_axis():
    model, data = scene()
    caster = TriangleCaster(model, data, DOWN)
    rays = np.array([[0.0, 0.0, 1.0], [0.1, -0.05, 1.0], [2.0, 2.0, 1.0]])  # box top twice, then past everything
    geom, depth, face = caster.cast(rays, max_depth_m=10.0)
    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "o0/box")
    assert list(geom) == [box, box, -1]
    np.testing.assert_allclose(depth[:2], 1.6, atol=1e-6)  # z, not the ray length
    assert np.isinf(depth[2]) and face[0] == face[1]  # one face of the box


def test_an_unknown_raycaster_names_the_key():
    model, data = scene()
    with pytest.raises(InputError, match="raycaster.*embree, mujoco.*'optix'"):
        raycast(model, data, DOWN, INTR, backend="optix")
