"""A toy task, written as a new task is: one package under ``stages/tasks/`` (this module is its
``__init__.py``) and one ``tasks.rim_drop`` block in ``params.yaml``.

One cube released over a wall of the container, tilted: it falls in, out, or stays on the
rim. It brings its own parameters and sampler and reuses the cuboid task's simulation,
scene and features (tests/test_toy_task.py copies it into a project and runs the pipeline).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from pipeline.params import FloatRange
from schemas.features import CLUSTER_FEATURES, FEATURE_WORDS, FEATURES_V1
from schemas.placement import EPISODES_V1, OBJECTS_V1, TRAJECTORY_V1
from stages.tasks.base import TASKS, Task
from stages.tasks.container import NominalContainer, sample_container
from stages.tasks.cuboid.task import CuboidScene, final_scene, simulate_scene
from stages.tasks.placement_features import placement_features
from stages.tasks.settings import PlacementTaskParams, TrainSettings


class RimDropParams(PlacementTaskParams):
    """``tasks.rim_drop`` (metres, radians): a cube released over the container's +x wall."""

    episodes: int = Field(40, ge=1, le=10_000_000, description="episodes to simulate")
    nominal_container: NominalContainer = NominalContainer()
    container_scale: FloatRange(1e-3, 100.0) = (0.9, 1.1)
    ground_half_extent_m: float = Field(1.0, ge=0.0, le=100.0, description="container x, y ~ U[-e, e]")
    cube_size_m: FloatRange(0.01, 1.0) = (0.1, 0.16)
    wall_offset_m: FloatRange(-1.0, 1.0) = (-0.12, 0.12)  # from the wall's centre line, along the container's x
    tilt_rad: FloatRange(0.0, math.pi) = (0.0, 0.8)
    release_clearance_m: float = Field(0.02, ge=0.0, le=1.0, description="bounding sphere gap above the rim")
    train: TrainSettings = TrainSettings(model="cnn_small")


def simulate_rim_drop_episode(p: RimDropParams, physics, episode: int, rng: np.random.Generator):
    container, scale = sample_container(p, rng)
    size = rng.uniform(*p.cube_size_m)
    along = container.inner_x_m / 2 + container.wall_m / 2 + rng.uniform(*p.wall_offset_m)
    c, s = math.cos(container.yaw_rad), math.sin(container.yaw_rad)
    offsets = np.array([[along * c, along * s]])
    euler = np.array([[rng.uniform(*p.tilt_rad), rng.uniform(*p.tilt_rad), rng.uniform(-math.pi, math.pi)]])
    scene = CuboidScene(container, scale, np.full((1, 3), size), offsets, euler, p.release_clearance_m)
    return simulate_scene(scene, physics, episode)


TASKS.add("rim_drop", Task(
    name="rim_drop", params_model=RimDropParams, episode_schema=EPISODES_V1, object_schema=OBJECTS_V1,
    trajectory_profile=TRAJECTORY_V1, features_schema=FEATURES_V1, simulate_episode=simulate_rim_drop_episode,
    extract_features=placement_features, final_scene=final_scene, mode_features=CLUSTER_FEATURES,
    feature_words=FEATURE_WORDS, doc="one cube released over a wall of the container",
))
