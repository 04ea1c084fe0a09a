"""Parameters of the imaging stages: the ``render`` and ``preprocess`` sections of ``params.yaml``."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from pipeline.params import FloatRange, Section
from stages.depth.bitmap import BitmapParams
from stages.depth.camera import Intrinsics
from stages.depth.kinect_params import KinectParams
from stages.depth.planes import PlaneRemovalParams
from stages.depth.sobel import INPUT_CHANNELS, SOBEL_INPUT, Channel
from stages.depth.viewpoint import ViewpointParams


class RandomiseParams(Section):
    """``render.randomise``: the sensor drawn anew for every episode of the training render
    (:mod:`stages.imaging.measurement`), so that the models do not learn one sensor's quirks.

    Off: every frame through the Kinect model as ``render.kinect`` sets it, the frame before
    from the same pose. The robustness suite's frames are never randomised.
    """

    enabled: bool = Field(True, description="draw the sensor per episode within the ranges below")
    sigma_scale: FloatRange(0.0, 10.0) = (0.6, 1.8)  # x the Kinect model's axial noise (sigma_z0_m, sigma_z_quad_m)
    regional_sigma_px: FloatRange(0.0, 1.0) = (0.0, 0.08)  # its low-frequency regional field, disparity px
    lateral_sigma_px: FloatRange(0.0, 5.0) = (0.4, 1.2)  # its lateral jitter, px
    dropout_prob: FloatRange(0.0, 1.0) = (0.3, 0.8)  # its edge dropout; thin-structure dropout 1.6 x this, at most 1
    calibration_scale_share: float = Field(0.03, ge=0.0, le=0.2, description="each frame's depth x U[1 - s, 1 + s]")
    calibration_offset_m: float = Field(0.01, ge=0.0, le=0.1, description="each frame's depth + U[-o, o], metres")
    camera_motion_translation_m: float = Field(0.015, ge=0.0, le=0.5,
                                               description="the frame before taken up to this far off along each axis")
    camera_motion_rotation_deg: float = Field(1.5, ge=0.0, le=30.0, description="and turned up to this about each axis")
    occluder_prob: float = Field(0.5, ge=0.0, le=1.0, description="share of frames before with the gripper and arm in view")
    gripper_side_m: FloatRange(0.0, 1.0) = (0.06, 0.14)  # each side of the gripper box, metres
    arm_width_m: FloatRange(0.0, 1.0) = (0.05, 0.1)  # the arm link's square section, metres
    arm_length_m: FloatRange(0.0, 5.0) = (0.2, 0.8)  # the forearm's length from the wrist, metres


class RenderParams(Section):
    """``render``: camera, viewpoints, sensor model, plane removal and sharding, for every task
    (a task's own camera and plane removal: ``tasks.<task>.render``, :class:`stages.tasks.settings.RenderSettings`)."""

    shard_episodes: int = Field(100, ge=1, le=100_000, description="episodes per shard (one Parquet + one MCAP file)")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="camera and sensor streams; another value: other views and noise")
    intrinsics: Intrinsics = Intrinsics()
    viewpoint: ViewpointParams = ViewpointParams()
    kinect: KinectParams = KinectParams()
    randomise: RandomiseParams = RandomiseParams()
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


class BeliefRandomiseParams(Section):
    """``preprocess.randomise``: what the preprocessing believes about each training frame, drawn
    off the truth (:mod:`stages.depth.shifts`): the container pose its crop and
    ``container_distance`` use, and the camera intrinsics it back-projects with. The
    robustness suite's frames are never randomised."""

    enabled: bool = Field(True, description="draw the beliefs per episode within the bounds below")
    container_position_m: float = Field(0.015, ge=0.0, le=0.5, description="up to this off in world x and y, metres")
    container_yaw_deg: float = Field(3.0, ge=0.0, le=45.0, description="up to this off in yaw, degrees")
    focal_share: float = Field(0.02, ge=0.0, le=0.3, description="fx, fy x U[1 - f, 1 + f]")
    principal_px: float = Field(5.0, ge=0.0, le=100.0, description="cx, cy + U[-c, c], pixels")


class PreprocessParams(Section):
    """``preprocess``: the bitmap and crop, and the input channels written, for every task (a
    task's own: ``tasks.<task>.preprocess``, :class:`stages.tasks.settings.PreprocessSettings`)."""

    bitmap: BitmapParams = BitmapParams()
    channels: tuple[Channel, ...] = Field(SOBEL_INPUT, description="input channels of every task (stages/depth/sobel.py)")
    heights: Literal["plane", "pose"] = Field(
        "plane", description="plane: heights above the ground plane fitted in each frame itself; pose: from the "
                             "camera's known pose (privileged: a real camera's pose is an estimate)")
    plane_fit: PlaneRemovalParams = PlaneRemovalParams(distance_threshold_m=0.012, iterations=50, max_fit_points=1000)
    plane_fit_stride_px: int = Field(4, ge=1, le=32, description="that fit on every n-th pixel of each row and column")
    register_before: Literal["ecc", "none"] = Field(
        "ecc", description="ecc: the frame before aligned to the frame after (stages/depth/registration.py) before "
                           "the change channel; none: taken as it is")
    randomise: BeliefRandomiseParams = BeliefRandomiseParams()

    @model_validator(mode="after")
    def _distinct(self) -> "PreprocessParams":
        if not self.channels or len(set(self.channels)) != len(self.channels):
            raise ValueError(f"channels: expected distinct channel names from {list(INPUT_CHANNELS)}, "
                             f"got {list(self.channels)}")
        return self
