"""Parameters of the imaging stages: the ``render`` and ``preprocess`` sections of ``params.yaml``."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from pipeline.params import Section
from stages.depth.bitmap import BitmapParams
from stages.depth.camera import Intrinsics
from stages.depth.kinect_params import KinectParams
from stages.depth.planes import PlaneRemovalParams
from stages.depth.sobel import INPUT_CHANNELS, SOBEL_INPUT, Channel
from stages.depth.viewpoint import ViewpointParams


class RenderParams(Section):
    """``render``: camera, viewpoints, sensor model, plane removal and sharding, for every task
    (a task's own camera and plane removal: ``tasks.<task>.render``, :class:`stages.tasks.settings.RenderSettings`)."""

    shard_episodes: int = Field(100, ge=1, le=100_000, description="episodes per shard (one Parquet + one MCAP file)")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="camera and sensor streams; another value: other views and noise")
    intrinsics: Intrinsics = Intrinsics()
    viewpoint: ViewpointParams = ViewpointParams()
    kinect: KinectParams = KinectParams()
    # 1.2 cm rather than 2: the container's inner floor is 2 cm above the ground, and the
    # noise sigma near the container (1-1.8 m) is 2-5 mm. The ground holds most of the valid
    # points, so 100 RANSAC hypotheses on 3000 points rarely miss it before the refits.
    plane_removal: PlaneRemovalParams = PlaneRemovalParams(distance_threshold_m=0.012, iterations=100,
                                                           max_fit_points=3000)
    raycast_step_px: int = Field(3, ge=1, le=8, description="coarse ray spacing (stages.depth.raycast); 1: every ray")
    raycaster: Literal["embree", "mujoco"] = Field(
        "embree", description="embree: boxes and meshes as triangles through Open3D's Embree where a scene has no "
                              "curved primitives (the same hits as MuJoCo's, faster); mujoco: mj_multiRay")
    max_depth_m: float = Field(10.0, gt=0.0, le=60.0, description="ideal depths beyond this count as nothing hit")
    min_valid_pixels: int = Field(500, ge=1, description="fewer measured pixels: flag 'sees_nothing'")
    point_cloud_stride_px: int = Field(4, ge=0, le=64, description="MCAP point cloud pixel spacing; 0: no cloud")

    @model_validator(mode="after")
    def _consistent(self) -> "RenderParams":
        if self.min_valid_pixels < self.plane_removal.ransac_n:
            # A frame kept as 'ok' must have enough points for the plane fit.
            raise ValueError(f"min_valid_pixels: expected at least plane_removal.ransac_n = "
                             f"{self.plane_removal.ransac_n}, got {self.min_valid_pixels}")
        return self


class PreprocessParams(Section):
    """``preprocess``: the bitmap and crop, and the input channels written, for every task (a
    task's own: ``tasks.<task>.preprocess``, :class:`stages.tasks.settings.PreprocessSettings`)."""

    bitmap: BitmapParams = BitmapParams()
    channels: tuple[Channel, ...] = Field(SOBEL_INPUT, description="input channels of every task (stages/depth/sobel.py)")

    @model_validator(mode="after")
    def _distinct(self) -> "PreprocessParams":
        if not self.channels or len(set(self.channels)) != len(self.channels):
            raise ValueError(f"channels: expected distinct channel names from {list(INPUT_CHANNELS)}, "
                             f"got {list(self.channels)}")
        return self
