"""Parameters of the imaging stages: the ``render`` and ``preprocess`` sections of ``params.yaml``."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from pipeline.params import Section, with_keys
from pipeline.registry import did_you_mean
from stages.depth.bitmap import BitmapParams
from stages.depth.camera import Intrinsics
from stages.depth.kinect_params import KinectParams
from stages.depth.planes import PlaneRemovalParams
from stages.depth.sobel import INPUT_CHANNELS, SOBEL_INPUT, Channel
from stages.depth.viewpoint import ViewpointParams
from stages.tasks import TASKS


class RenderParams(Section):
    """``render``: camera, viewpoints, sensor model, plane removal and sharding."""

    shard_episodes: int = Field(100, ge=1, le=100_000, description="episodes per shard (one Parquet + one MCAP file)")
    seed: int = Field(0, ge=0, le=2**31 - 1, description="camera and sensor streams; another value: other views and noise")
    intrinsics: Intrinsics = Intrinsics()
    viewpoint: ViewpointParams = ViewpointParams()
    task_viewpoint: dict[str, dict[str, Any]] = Field(
        {}, description="task -> the viewpoint keys that differ for it (e.g. a closer, steeper camera)")
    kinect: KinectParams = KinectParams()
    # 1.2 cm rather than 2: the container's inner floor is 2 cm above the ground, and
    # the noise sigma near the container (1-1.8 m) is 2-5 mm. The ground holds most of the
    # valid points (about 70 %), so 100 RANSAC hypotheses on 3000 points miss it with a
    # probability under 1e-6 before the least-squares refits: 40 % of the fit's time saved.
    plane_removal: PlaneRemovalParams = PlaneRemovalParams(distance_threshold_m=0.012, iterations=100,
                                                           max_fit_points=3000)
    plane_removal_tasks: tuple[str, ...] = Field(("cuboid_placement", "cuboid_placement_single"),
                                                 description="tasks whose ground plane is removed (SPEC A5: A1)")
    raycast_step_px: int = Field(3, ge=1, le=8, description="coarse ray spacing (stages.depth.raycast); 1: every ray")
    raycaster: Literal["embree", "mujoco"] = Field(
        "embree", description="embree: boxes and meshes as triangles through Open3D's Embree where a scene has no "
                              "curved primitives (the same hits, 2.3x faster on the YCB clutter); mujoco: mj_multiRay")
    max_depth_m: float = Field(10.0, gt=0.0, le=60.0, description="ideal depths beyond this count as nothing hit")
    min_valid_pixels: int = Field(500, ge=1, description="fewer measured pixels: flag 'sees_nothing'")
    point_cloud_stride_px: int = Field(4, ge=0, le=64, description="MCAP point cloud pixel spacing; 0: no cloud")

    @field_validator("task_viewpoint")
    @classmethod
    def _viewpoint_keys(cls, value: dict[str, dict[str, Any]], info: ValidationInfo) -> dict[str, dict[str, Any]]:
        for task, keys in value.items():
            try:
                with_keys(info.data.get("viewpoint", ViewpointParams()), keys)
            except ValueError as error:
                raise ValueError(f"{task}: {error}") from None
        return value

    @model_validator(mode="after")
    def _consistent(self) -> "RenderParams":
        for key, names in (("plane_removal_tasks", self.plane_removal_tasks), ("task_viewpoint", self.task_viewpoint)):
            for name in names:
                if name not in TASKS:
                    raise ValueError(f"{key}: unknown task {name!r}.{did_you_mean(name, set(TASKS))}"
                                     f" Known tasks: {', '.join(TASKS)}")
        if self.min_valid_pixels < self.plane_removal.ransac_n:
            # A frame kept as 'ok' must have enough points for the plane fit.
            raise ValueError(f"min_valid_pixels: expected at least plane_removal.ransac_n = "
                             f"{self.plane_removal.ransac_n}, got {self.min_valid_pixels}")
        return self

    def viewpoint_of(self, task: str) -> ViewpointParams:
        """The viewpoint ranges of ``task``: ``viewpoint`` with its ``task_viewpoint`` keys."""
        return with_keys(self.viewpoint, self.task_viewpoint.get(task, {}))

    def plane_params(self, task: str) -> PlaneRemovalParams:
        """Plane removal for ``task``: enabled when switched on and the task is listed."""
        enabled = self.plane_removal.enabled and task in self.plane_removal_tasks
        return self.plane_removal.model_copy(update={"enabled": enabled})


class PreprocessParams(Section):
    """``preprocess``: the bitmap and crop, and the input channels written."""

    bitmap: BitmapParams = BitmapParams()
    channels: tuple[Channel, ...] = Field(SOBEL_INPUT, description="input channels of every task (stages/depth/sobel.py)")
    task_channels: dict[str, tuple[Channel, ...]] = Field(
        {}, description="task -> its channels instead (a raw-depth model variant needs 'depth')")
    task_bitmap: dict[str, dict[str, Any]] = Field(
        {}, description="task -> the bitmap keys that differ for it (e.g. a wider crop_margin)")

    @model_validator(mode="after")
    def _distinct(self) -> "PreprocessParams":
        for key, names in [("channels", self.channels), *((f"task_channels.{t}", c) for t, c in self.task_channels.items())]:
            if not names or len(set(names)) != len(names):
                raise ValueError(f"{key}: expected distinct channel names from {list(INPUT_CHANNELS)}, got {list(names)}")
        return self

    @field_validator("task_bitmap")
    @classmethod
    def _bitmap_keys(cls, value: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        for task, keys in value.items():
            try:
                with_keys(BitmapParams(), keys)
            except ValueError as error:
                raise ValueError(f"{task}: {error}") from None
        return value

    def bitmap_of(self, task: str) -> BitmapParams:
        """The bitmap and crop parameters of ``task``: ``bitmap`` with its ``task_bitmap`` keys."""
        return with_keys(self.bitmap, self.task_bitmap.get(task, {}))

    def channels_of(self, task: str) -> tuple[str, ...]:
        """The channels ``task``'s preprocessed inputs hold, in order."""
        return tuple(self.task_channels.get(task, self.channels))
