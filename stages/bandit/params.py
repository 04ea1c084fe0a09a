"""Parameters of stage ``bandit`` (SPEC C, thesis ch. 3): every knob of both studies.

``BanditParams`` is the ``bandit`` section of ``params.yaml``. Costs are per study in
that study's unit: kJ/m (energy per distance travelled) for mobility, kJ/cm^3 (energy
per volume excavated) for excavation. Actions are named by the keys of
``nominal_costs`` (YAML keeps their order, which is the action order of every table).

Numerical meaning of "the preferred mode is (not) optimal" (thesis eq. 3.14): with mean
off-nominal deviations ``Delta_i``, the OMAB-optimal action is
``a* = argmin_i [Delta_i - lambda 1{i = P}]``. ``deviation_optimal`` must make ``a* = P``
(``Delta_P - lambda < min_{i != P} Delta_i``) and ``deviation_suboptimal`` must make
``a* != P`` (``Delta_P - lambda > min_{i != P} Delta_i``); the defaults do so by -8 and
+6 kJ/m. A section that breaks either is refused, since the scenario names would lie.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, NonNegativeFloat, PositiveFloat, ValidationInfo, field_validator, model_validator

from pipeline.params import Section

SCENARIOS = (
    "stationary_optimal",
    "stationary_suboptimal",
    "step_to_suboptimal",
    "step_to_optimal",
    "drift_to_suboptimal",
    "drift_to_optimal",
)

RGB = Annotated[tuple[float, float, float], Field(description="mean RGB of a camera region of interest (0-255)")]
Costs = dict[str, PositiveFloat]


def _same_actions(value: dict[str, float], info: ValidationInfo) -> dict[str, float]:
    """Refuse a per-action mapping whose keys are not those of ``nominal_costs``."""
    nominal = info.data.get("nominal_costs")
    if nominal is not None and list(value) != list(nominal):
        raise ValueError(f"needs one value per action, in the order of nominal_costs: {', '.join(nominal)}")
    return value


def _at_least_nominal(value: dict[str, float], info: ValidationInfo) -> dict[str, float]:
    """Nominal costs are the minima over conditions (thesis sec. 3.1), so measured costs may not be lower."""
    _same_actions(value, info)
    nominal = info.data.get("nominal_costs") or {}
    low = [f"{k} {v} < {nominal[k]}" for k, v in value.items() if k in nominal and v < nominal[k]]
    if low:
        raise ValueError(f"costs below the nominal (minimum) cost: {', '.join(low)}")
    return value


class _Study(Section):
    """Knobs shared by both studies: policy parameters, actions and the preferred mode."""

    steps: int = Field(500, ge=1, le=100_000, description="decision steps per run")
    epsilon: float = Field(0.1, ge=0.0, le=1.0, description="exploration rate of epsilon-greedy OMAB")
    alpha: float = Field(0.1, gt=0.0, lt=1.0, description="incremental-update rate of PIU / PIU-ED")
    preference_lambda: float = Field(7.0, gt=0.0, description="lambda: deviation allowed the preferred mode (cost)")
    nominal_costs: Costs = Field(default_factory=dict, min_length=2, max_length=64,
                                 description="a-priori minimum cost per action")
    preferred: str = Field("", description="operator-preferred action P (a key of nominal_costs)")
    noise_cv: float = Field(0.5, ge=0.0, le=5.0, description="coefficient of variation of the gamma deviation")
    signal_noise: float = Field(2.0, ge=0.0, le=100.0, description="sd of the exteroceptive signal per channel (RGB)")

    @field_validator("preferred")
    @classmethod
    def _preferred_is_an_action(cls, value: str, info: ValidationInfo) -> str:
        nominal = info.data.get("nominal_costs")
        if nominal is not None and value not in nominal:
            raise ValueError(f"{value!r} is not among the actions: {', '.join(nominal)}")
        return value


class MobilityParams(_Study):
    """Mobility-mode study of thesis fig. 3.6 (RoboSimian); costs in kJ/m."""

    nominal_costs: Costs = Field(
        default_factory=lambda: {"driving": 15.0, "inchworming": 25.0, "sculling": 32.5, "wheel_walking": 50.0},
        min_length=2, max_length=64, description="nominal cost per mode, kJ/m (thesis sec. 3.6)")
    preferred: str = "driving"
    deviation_optimal: dict[str, NonNegativeFloat] = Field(
        default_factory=lambda: {"driving": 1.0, "inchworming": 2.0, "sculling": 3.0, "wheel_walking": 4.0},
        description="mean off-nominal deviation per mode (kJ/m) on terrain where the preferred mode is optimal")
    deviation_suboptimal: dict[str, NonNegativeFloat] = Field(
        default_factory=lambda: {"driving": 15.0, "inchworming": 2.0, "sculling": 3.0, "wheel_walking": 4.0},
        description="mean off-nominal deviation per mode (kJ/m) where it is not (driving slips: 30 kJ/m)")
    change_step: int = Field(150, ge=1, description="step of the step change, and start of the drift")
    drift_end_step: int = Field(300, ge=2, description="step at which the linear drift ends")
    scenarios: tuple[str, ...] = Field(SCENARIOS, min_length=1, description="scenarios to run (default: all six)")
    signal_rgb_optimal: RGB = (186.3, 175.0, 130.7)  # thesis fig. 3.8 ROI
    signal_rgb_suboptimal: RGB = (175.388, 164.088, 119.788)  # 18.9 darker: the size of the fig. 3.11 jump
    slope_window: int = Field(100, ge=1, description="final steps over which the slope is measured")
    adaptation_share: float = Field(0.25, gt=0.0, lt=1.0, description="share of the achievable gap to recover")
    adaptation_min_gap: float = Field(2.0, gt=0.0, description="smallest policy gap (kJ/m) that counts as a change")
    adaptation_window: int = Field(10, ge=1, le=1000, description="trailing steps averaged in the adaptation test")

    @field_validator("deviation_optimal")
    @classmethod
    def _preferred_optimal(cls, value: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        _same_actions(value, info)
        margin = _preference_margin(value, info)
        if margin is not None and margin >= 0:
            raise ValueError("the preferred mode must be optimal here: Delta_P - lambda exceeds the best "
                             f"alternative's Delta by {margin:g}")
        return value

    @field_validator("deviation_suboptimal")
    @classmethod
    def _preferred_suboptimal(cls, value: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        _same_actions(value, info)
        margin = _preference_margin(value, info)
        if margin is not None and margin <= 0:
            raise ValueError("the preferred mode must not be optimal here: Delta_P - lambda is "
                             f"{-margin:g} below the best alternative's Delta")
        return value

    @field_validator("scenarios")
    @classmethod
    def _known_scenarios(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = [s for s in value if s not in SCENARIOS]
        if unknown or len(set(value)) != len(value):
            raise ValueError(f"expected distinct names among {', '.join(SCENARIOS)}; bad: {unknown or 'duplicates'}")
        return value

    @model_validator(mode="after")
    def _steps_fit(self) -> "MobilityParams":
        if not self.change_step < self.drift_end_step <= self.steps:
            raise ValueError(f"need change_step < drift_end_step <= steps, got {self.change_step}, "
                             f"{self.drift_end_step}, {self.steps}")
        if self.slope_window > self.steps:
            raise ValueError(f"slope_window {self.slope_window} is longer than steps {self.steps}")
        return self


def _preference_margin(deviation: dict[str, float], info: ValidationInfo) -> float | None:
    """``(Delta_P - lambda) - min_{i != P} Delta_i``, or None when a needed field failed."""
    preferred, lam = info.data.get("preferred"), info.data.get("preference_lambda")
    if preferred is None or lam is None or preferred not in deviation:
        return None
    return deviation[preferred] - lam - min(v for k, v in deviation.items() if k != preferred)


class ExcavationParams(_Study):
    """Excavation study of thesis sec. 3.7 (SURROGATE multi-tool); costs in kJ/cm^3.

    The substrate is scripted: a hard crust that only ``crust_breakers`` break, then
    sand. ``crust_costs`` and ``sand_costs`` are the mean measured costs there (our
    choice: the thesis gives only the nominal costs). With the thesis's signal numbers
    (jump 18.9, scale 0.056) PIU-ED's rate after the break is only 1.058 alpha, so the
    PIU / PIU-ED split needs raking's crust cost within about 1.285-1.33 kJ/cm^3 given
    the other defaults (1.31 is near the middle). Hence deterministic defaults, like the
    thesis's single run: a little cost or signal noise already breaks the thesis's
    sequences in a share of the runs (the shares: docs/performance.md, "Measured choices").
    """

    steps: int = Field(8, ge=1, le=10_000)
    preference_lambda: float = Field(0.05, gt=0.0)
    nominal_costs: Costs = Field(
        default_factory=lambda: {"sweeping": 0.025, "raking": 0.05, "chomping": 0.1}, min_length=2, max_length=64,
        description="nominal cost per mode, kJ/cm^3, measured in sand (thesis sec. 3.7)")
    preferred: str = "raking"
    crust_costs: dict[str, PositiveFloat] = Field(
        default_factory=lambda: {"sweeping": 1.0, "raking": 1.31, "chomping": 0.6},
        description="mean cost per mode on the crust, kJ/cm^3 (little volume removed but by chomping)")
    sand_costs: dict[str, PositiveFloat] = Field(
        default_factory=lambda: {"sweeping": 0.027, "raking": 0.052, "chomping": 0.11},
        description="mean cost per mode in the sand below, kJ/cm^3 (close to nominal)")
    crust_breakers: tuple[str, ...] = Field(("chomping",), min_length=1, description="modes that break the crust")
    crust_rgb: RGB = (250.6, 252.2, 252.6)  # thesis fig. 3.11 left: foam-board crust
    sand_rgb: RGB = (240.1, 241.4, 241.1)  # fig. 3.11 right: sand exposed (L2 jump 18.9)
    noise_cv: float = Field(0.0, ge=0.0, le=5.0)
    signal_noise: float = Field(0.0, ge=0.0, le=100.0)
    sequence_length: int = Field(4, ge=1, description="leading actions compared with the thesis's sequences")

    @field_validator("crust_costs", "sand_costs")
    @classmethod
    def _costs_at_least_nominal(cls, value: dict[str, float], info: ValidationInfo) -> dict[str, float]:
        return _at_least_nominal(value, info)

    @field_validator("crust_breakers")
    @classmethod
    def _breakers_are_actions(cls, value: tuple[str, ...], info: ValidationInfo) -> tuple[str, ...]:
        nominal = info.data.get("nominal_costs")
        unknown = [a for a in value if nominal is not None and a not in nominal]
        if unknown:
            raise ValueError(f"{', '.join(unknown)} not among the actions: {', '.join(nominal)}")
        return value

    @model_validator(mode="after")
    def _sequence_fits(self) -> "ExcavationParams":
        if self.sequence_length > self.steps:
            raise ValueError(f"sequence_length {self.sequence_length} is longer than steps {self.steps}")
        return self


class BanditParams(Section):
    """``bandit``: seeding, run count, PIU-ED's signal handling and both studies."""

    seed: int = Field(0, ge=0, le=2**63 - 1, description="root seed; every study, scenario and stream spawns from it")
    # ~0.2 GB per 1000 runs of the six 500-step scenarios: the cap keeps it within a laptop's memory.
    runs: int = Field(1000, ge=1, le=10_000, description="independent runs per scenario (thesis: >= 1000)")
    psi: float = Field(0.56, ge=0.0, description="PIU-ED deadband on the scaled signal change (thesis 0.56)")
    signal_scale: float = Field(0.056, gt=0.0, description="phi_Delta = scale * ||phi(t+1) - phi(t)|| (thesis 0.056)")
    confidence: float = Field(0.95, gt=0.0, lt=1.0, description="level of the confidence bands and intervals")
    mobility: MobilityParams = Field(default_factory=MobilityParams)
    excavation: ExcavationParams = Field(default_factory=ExcavationParams)
