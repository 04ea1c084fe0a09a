"""``tasks.stacking`` in ``params.yaml`` (SPEC A3): every range the stacking task samples from."""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from pipeline.params import FloatRange, IntRange
from stages.tasks.physics import SLEEP_TOLERANCE_DOC
from stages.tasks.settings import PlacementTaskParams, PreprocessSettings, TrainSettings
from stages.tasks.ycb import ASSETS_DIR_DOC, DEFAULT_ASSETS_DIR

# MuJoCo's default contact impedance (0.9, 0.95) softens a contact the lighter its bodies
# are against the load they carry (the regularisation grows with 1 / mass): a 28 g foam
# brick under a 0.73 kg wood block sinks millimetres and tilts, and a tall stack creeps
# over within a second or never comes to rest. Impedance 0.99 at the 5 ms step keeps such
# stacks standing for a few more steps (docs/performance.md, "Measured choices").
CONTACT_SOLIMP = (0.99, 0.999, 0.001)

# The YCB objects with six flat faces (SOURCES.md section 3), in the thesis's spirit of
# "varied YCB box-like objects".
BOX_TYPES = (
    "003_cracker_box", "004_sugar_box", "008_pudding_box", "009_gelatin_box", "036_wood_block", "061_foam_brick",
)


class StackingParams(PlacementTaskParams):
    """``tasks.stacking`` in ``params.yaml`` (metres, radians, seconds).

    Its images also hold the raw bitmap (``depth``, for SPEC A6's raw-depth variant) and the
    height ``change`` since the frame before the release, which its own model reads.
    """

    episodes: int = Field(5_000, ge=1, le=10_000_000, description="episodes to simulate")
    assets_dir: str = Field(DEFAULT_ASSETS_DIR, min_length=1, description=ASSETS_DIR_DOC)
    stack_box_types: tuple[str, ...] = BOX_TYPES
    placed_box_types: tuple[str, ...] = BOX_TYPES
    n_stack: IntRange(1, 8) = (1, 4)
    face_weights: tuple[float, float, float] = Field(
        (0.6, 0.3, 0.1), description="probabilities of standing on the largest, middle and smallest face"
    )
    min_stance_ratio: float = Field(
        0.45, ge=0.0, le=10.0,
        description="a stack member stands on a side or end face only if that face's shorter side is at least "
                    "this times the member's height; otherwise flat (a narrow edge topples under the boxes above)",
    )
    ground_half_extent_m: float = Field(1.0, ge=0.0, le=5.0, description="stack base x, y ~ U[-e, e]")
    member_offset_fraction: FloatRange(-1.0, 1.0) = (-0.3, 0.3)
    member_yaw_rad: FloatRange(-math.pi, math.pi) = (-0.4, 0.4)
    release_offset_fraction: FloatRange(-5.0, 5.0) = (-1.2, 1.2)
    release_yaw_rad: FloatRange(-math.pi, math.pi) = (-0.5, 0.5)
    release_tilt_rad: FloatRange(-math.pi / 2, math.pi / 2) = (-0.3, 0.3)
    release_clearance_m: FloatRange(0.0, 1.0) = (0.005, 0.05)
    release_down_speed_m_s: FloatRange(0.0, 5.0) = (0.0, 0.3)
    release_side_speed_m_s: FloatRange(0.0, 5.0) = (0.0, 0.3)
    stack_settle_s: float = Field(2.0, gt=0.0, le=10.0, description="longest settle of the stack before the release")
    stack_collapse_m: float = Field(
        0.01, gt=0.0, le=1.0, description="a member moving more while the stack settles: status stack_collapsed"
    )
    workspace_m: float = Field(0.6, gt=0.0, le=10.0, description="side of the virtual workspace (container_* columns)")
    contact_solimp: tuple[float, float, float] = Field(
        CONTACT_SOLIMP, description="MuJoCo solimp (d0, dwidth, width in m) of every geom; see CONTACT_SOLIMP"
    )
    # Off by default, as for clutter_placement (stages.tasks.physics, "island sleeping").
    sleep_tolerance_m_s: float = Field(0.0, ge=0.0, le=0.1, description=SLEEP_TOLERANCE_DOC)
    preprocess: PreprocessSettings = PreprocessSettings(channels=("gx", "gy", "magnitude", "depth", "change"))
    train: TrainSettings = TrainSettings(model="cnn_small", channels=("gx", "gy", "magnitude", "change"), epochs=20)

    @field_validator("stack_box_types", "placed_box_types")
    @classmethod
    def _known_boxes(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = [v for v in value if v not in BOX_TYPES]
        if not value or unknown:
            raise ValueError(f"expected a non-empty list of YCB boxes among {list(BOX_TYPES)}, unknown {unknown}")
        return value

    @field_validator("contact_solimp")
    @classmethod
    def _solimp(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        d0, d_width, width = value
        if not (0.0 < d0 < 1.0 and 0.0 < d_width < 1.0 and 0.0 < width <= 0.1):
            raise ValueError("expected (d0, dwidth, width_m) with 0 < d0, dwidth < 1 and 0 < width_m <= 0.1")
        return value

    @field_validator("face_weights")
    @classmethod
    def _weights(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if min(value) < 0 or sum(value) <= 0:
            raise ValueError("expected three non-negative weights (flat, side, upright) with a positive sum")
        return value


# --- scenes ------------------------------------------------------------------------------
