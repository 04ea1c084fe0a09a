"""The switches and constants of the Kinect v1 model (:mod:`stages.depth.kinect`), with their sources."""

from __future__ import annotations

from pydantic import Field, model_validator

from stages.depth.camera import ParamsModel


class KinectParams(ParamsModel):
    """Switches and constants of the Kinect v1 model (defaults: every effect on).

    Geometry and quantisation: ``baseline_m`` = 0.075 m and ``disparity_focal_px`` =
    580 px (Khoshelham & Elberink 2012); ``subpixel_step_px`` = 1/8 px (Konolige &
    Mihelich). The depth step is ``z^2 step / (f_d b)`` = 2.87e-3 z^2 m (the real frames of
    shared/real-depth against it: docs/performance.md, "Measured choices"). ``f_d`` is the IR camera's
    focal length, kept apart from the output intrinsics because registering depth to
    another camera does not change its values.

    Axial noise: Nguyen et al. 2012 fit sigma_z(z) = 0.0012 + 0.0019 (z - 0.4)^2 m for
    surfaces facing the camera. The model treats it as the total per-pixel standard
    deviation and splits it, in disparity, into the regional field
    (``regional_sigma_px``), quantisation (step^2 / 12) and white Gaussian noise (the
    remainder, at least ``min_white_fraction`` of the total). Patch fits remove the
    smooth regional part, as they do on real frames.

    Lateral: Nguyen et al. measure ~0.8 px lateral noise at edges; a displacement of
    ``lateral_sigma_px`` = 0.75 px per axis, rounded to the nearest pixel, gives an edge
    position error of sqrt(0.75^2 + 1/12) ~ 0.8 px (after Handa et al. / Barron & Malik,
    who shift the pixel lookup randomly but interpolate, which makes flying pixels).

    Dropout, range and grazing thresholds are project choices in the spirit of
    BlenSor's window-based invalidation: the sensor's block matching fails where its
    window straddles a disparity jump or sees a structure thinner than the window.
    The 0.5-6 m range and the 75 degree incidence cut are project choices (Khoshelham &
    Elberink quote 0.5-5 m; Nguyen's angular term grows without bound towards 90 deg).
    """

    projector_shadow: bool = True
    disparity_noise: bool = True
    quantise_disparity: bool = True
    regional_field: bool = True
    lateral_jitter: bool = True
    edge_dropout: bool = True
    thin_dropout: bool = True
    range_limits: bool = True
    grazing_limit: bool = True

    baseline_m: float = Field(0.075, gt=0.0, le=1.0)
    disparity_focal_px: float = Field(580.0, gt=0.0)
    subpixel_step_px: float = Field(0.125, gt=0.0, le=1.0)
    sigma_z0_m: float = Field(0.0012, ge=0.0)  # Nguyen 2012, constant term
    sigma_z_quad_m: float = Field(0.0019, ge=0.0)  # Nguyen 2012, per (m - 0.4 m)^2
    sigma_z_ref_m: float = Field(0.4, ge=0.0)  # Nguyen 2012, z offset of the quadratic
    min_white_fraction: float = Field(0.25, ge=0.0, le=1.0)
    regional_sigma_px: float = Field(0.04, ge=0.0)  # disparity px: 0.9 mm at 1 m, 3.7 mm at 2 m (1 sigma)
    regional_cell_px: int = Field(32, ge=4, le=512)  # correlation scale of the field, px
    lateral_sigma_px: float = Field(0.75, ge=0.0, le=5.0)
    edge_window_px: int = Field(5, ge=3, le=31)
    edge_threshold_px: float = Field(1.0, gt=0.0)  # disparity range within the window
    edge_dropout_prob: float = Field(0.5, ge=0.0, le=1.0)
    thin_window_px: int = Field(5, ge=3, le=31)
    thin_threshold_px: float = Field(1.0, gt=0.0)  # disparity above the window's opening
    thin_dropout_prob: float = Field(0.8, ge=0.0, le=1.0)
    min_range_m: float = Field(0.5, ge=0.0)
    max_range_m: float = Field(6.0, gt=0.0)
    max_incidence_deg: float = Field(75.0, gt=0.0, lt=90.0)

    @model_validator(mode="after")
    def _check_consistent(self) -> "KinectParams":
        if self.min_range_m >= self.max_range_m:
            raise ValueError(
                f"min_range_m, max_range_m: expected min_range_m < max_range_m, "
                f"got {self.min_range_m!r} >= {self.max_range_m!r}"
            )
        for key in ("edge_window_px", "thin_window_px"):
            if getattr(self, key) % 2 == 0:
                raise ValueError(f"{key}: expected an odd window size in pixels, got {getattr(self, key)!r}")
        return self

    @property
    def fb_px_m(self) -> float:
        """Disparity-depth constant f_d * b (pixel metres): d = fb / z."""
        return self.disparity_focal_px * self.baseline_m
