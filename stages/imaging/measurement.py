"""How an episode's frames are measured: the sensor model, and what differs between the frame
after the placement and the frame before it.

:func:`draw_measurement` makes every draw of one episode from a generator of its own (stream
``<task>.measurement`` for the training render's randomisation, ``<task>.shift.<name>`` for
a robustness-suite shift), so the camera and Kinect streams, and with them the frames of a
render without randomisation, stay what they were. :func:`measure` turns an ideal depth
image into a measured one through the chosen sensor.

Randomisation (``render.randomise``, :class:`stages.imaging.params.RandomiseParams`) draws
per episode: the Kinect model's noise, jitter and dropout constants within ranges (shared
by the episode's two frames: one sensor), a depth calibration error per frame, a camera
motion between the two frames and, with some probability, the robot's gripper and arm in
the frame before the release. The suite's shifts (:mod:`stages.depth.shifts`) draw one
family each, at its magnitude.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.depth.camera import Intrinsics
from stages.depth.kinect import simulate_kinect
from stages.depth.kinect_params import KinectParams
from stages.depth.sensor_recipes import fankhauser_tof, khoshelham_elberink
from stages.depth.shifts import (
    CalibrationShift,
    CameraMotionShift,
    NoiseShift,
    OccluderShift,
    Shift,
    apply_calibration,
    draw_calibration,
    draw_motion,
    move,
)
from stages.depth.viewpoint import CameraPose
from stages.imaging.params import RandomiseParams

NO_CALIBRATION = (1.0, 0.0)


@dataclass(frozen=True)
class Measurement:
    """Everything drawn for one episode's frames.

    Attributes:
        kinect: The Kinect model's constants, for both frames.
        recipe: Another sensor's model in place of the Kinect's (a suite shift), or None.
        after_calibration, before_calibration: (scale, offset in metres) of each frame's depth.
        before_translation_m, before_rotation_rad: The camera motion from the frame before
            to the frame after, or None: the same pose.
        occluder: The gripper and arm in the frame before, or None.
    """

    kinect: KinectParams
    recipe: NoiseShift | None = None
    after_calibration: tuple[float, float] = NO_CALIBRATION
    before_calibration: tuple[float, float] = NO_CALIBRATION
    before_translation_m: np.ndarray | None = None
    before_rotation_rad: np.ndarray | None = None
    occluder: OccluderShift | None = None

    def before_pose(self, pose: CameraPose) -> CameraPose:
        """The pose the frame before the release is taken from."""
        if self.before_translation_m is None:
            return pose
        return move(pose, self.before_translation_m, self.before_rotation_rad)


def _randomised_kinect(kinect: KinectParams, ranges: RandomiseParams, rng: np.random.Generator) -> KinectParams:
    sigma = rng.uniform(*ranges.sigma_scale)
    dropout = rng.uniform(*ranges.dropout_prob)
    return kinect.model_copy(update={
        "sigma_z0_m": kinect.sigma_z0_m * sigma, "sigma_z_quad_m": kinect.sigma_z_quad_m * sigma,
        "regional_sigma_px": float(rng.uniform(*ranges.regional_sigma_px)),
        "lateral_sigma_px": float(rng.uniform(*ranges.lateral_sigma_px)),
        "edge_dropout_prob": float(dropout), "thin_dropout_prob": float(min(1.0, dropout * 1.6)),
    })


def draw_measurement(kinect: KinectParams, randomise: RandomiseParams | None, shift: Shift | None,
                     rng: np.random.Generator | None) -> Measurement:
    """The measurement of one episode: the Kinect model as set, randomised within
    ``randomise`` (training), or changed by one suite ``shift``; ``rng``: the episode's own
    generator for these draws (unused, and may be None, without randomisation or shift).

    Draw order (randomisation): sigma scale, dropout, regional sigma, lateral sigma, the two
    calibrations (after, before), the camera motion, the occluder's presence and size.
    """
    if shift is not None:
        if isinstance(shift, CalibrationShift):
            return Measurement(kinect, after_calibration=draw_calibration(shift.scale_share, shift.offset_m, rng),
                               before_calibration=draw_calibration(shift.scale_share, shift.offset_m, rng))
        if isinstance(shift, NoiseShift):
            return Measurement(kinect, recipe=shift)
        if isinstance(shift, CameraMotionShift):
            translation, rotation = draw_motion(shift.translation_m, shift.rotation_deg, rng)
            return Measurement(kinect, before_translation_m=translation, before_rotation_rad=rotation)
        if isinstance(shift, OccluderShift):
            return Measurement(kinect, occluder=shift)
        return Measurement(kinect)  # a preprocessing shift: the frames as rendered
    if randomise is None or not randomise.enabled:
        return Measurement(kinect)
    drawn = _randomised_kinect(kinect, randomise, rng)
    after = draw_calibration(randomise.calibration_scale_share, randomise.calibration_offset_m, rng)
    before = draw_calibration(randomise.calibration_scale_share, randomise.calibration_offset_m, rng)
    translation, rotation = draw_motion(randomise.camera_motion_translation_m, randomise.camera_motion_rotation_deg, rng)
    occluder = None
    if rng.random() < randomise.occluder_prob:
        side = rng.uniform(*randomise.gripper_side_m, size=3)
        occluder = OccluderShift(gripper_m=tuple(float(s) for s in side),
                                 arm_width_m=float(rng.uniform(*randomise.arm_width_m)),
                                 arm_length_m=float(rng.uniform(*randomise.arm_length_m)))
    return Measurement(drawn, after_calibration=after, before_calibration=before, before_translation_m=translation,
                       before_rotation_rad=rotation, occluder=occluder)


def measure(ideal_m: np.ndarray, intrinsics: Intrinsics, measurement: Measurement, calibration: tuple[float, float],
            rng: np.random.Generator) -> np.ndarray:
    """One frame's measured depth (float32 metres, NaN = none) from its ideal depth: the
    measurement's sensor (the Kinect model, or a recipe), then the frame's calibration."""
    recipe = measurement.recipe
    if recipe is None:
        measured = simulate_kinect(ideal_m, intrinsics, measurement.kinect, rng)
    elif recipe.recipe == "khoshelham_elberink":
        measured = khoshelham_elberink(ideal_m, intrinsics, recipe.khoshelham_elberink, rng)
    else:
        measured = fankhauser_tof(ideal_m, intrinsics, recipe.fankhauser_tof, rng)
    if calibration != NO_CALIBRATION:
        measured = apply_calibration(measured, *calibration)
    return measured
