"""Parameters of the mode stages: the ``modes``, ``labels`` and ``actions`` sections of ``params.yaml``."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from pipeline.params import Section
from pipeline.registry import did_you_mean
from stages.tasks import TASKS


class ModesParams(Section):
    """``modes``: the DBSCAN sweep, its score and the key rules."""

    min_samples: list[int] = Field([20, 40, 80], min_length=1, description="DBSCAN min_samples candidates")
    eps_quantiles: list[float] = Field([0.85, 0.9, 0.95], min_length=1, description="quantiles of the k-distance curve")
    max_noise_share: float = Field(0.10, gt=0.0, le=1.0, description="clusterings with more noise are rejected")
    noise_penalty: float = Field(1.0, ge=0.0, le=100.0, description="score = silhouette - penalty * noise share")
    silhouette_sample: int = Field(4000, ge=100, le=1_000_000, description="points sampled for the silhouette")
    seed: int = Field(0, ge=0, description="seed of the silhouette sample")
    exemplars: int = Field(12, ge=1, le=1000, description="placements nearest each centroid kept as exemplars")
    key_min_difference: float = Field(0.5, gt=0.0, le=10.0, description="sd a feature must differ to name a mode")
    match_max_distance: float = Field(1.5, gt=0.0, le=100.0, description="sd within which a mode keeps an old key")

    def model_post_init(self, _context: Any) -> None:
        if any(k < 2 for k in self.min_samples):
            raise ValueError(f"modes.min_samples = {self.min_samples}: every value must be >= 2")
        if any(not 0.0 < q <= 1.0 for q in self.eps_quantiles):
            raise ValueError(f"modes.eps_quantiles = {self.eps_quantiles}: every value must lie in (0, 1]")


class LabelsParams(Section):
    """``labels``: what to do with a label whose mode no longer exists."""

    orphans: Literal["fail", "warn"] = Field("fail", description="fail the pipeline or warn on orphaned labels")


ALL_PRIMITIVES = ("no_action", "push_towards_centre", "regrasp_and_place")
DEFAULT_CANDIDATES = {"cuboid_placement": ALL_PRIMITIVES, "cuboid_placement_single": ALL_PRIMITIVES,
                      "clutter_placement": (*ALL_PRIMITIVES, "press_down"),
                      "stacking": ("no_action", "regrasp_and_place", "clear_and_restart")}


class ActionsParams(Section):
    """``actions``: which primitives each task tries on its failure modes, how often, and their params.

    ``primitives.<name>`` overrides the primitive's own parameter model
    (:mod:`stages.actions`); the stage checks those values and the primitive names of
    ``candidates`` against the registry before any trial (:mod:`stages.actions.checks`),
    so that this section, which every stage's params model holds, imports no primitive.
    Trial randomness comes from ``simulate.seed`` through a stream of its own
    (:mod:`stages.modes.actions`).
    """

    episodes_per_mode: int = Field(200, ge=1, le=1_000_000, description="failed placements drawn per mode")
    trials: int = Field(5, ge=1, le=1000, description="trials of each candidate on each drawn placement")
    candidates: dict[str, tuple[str, ...]] = Field(default_factory=lambda: dict(DEFAULT_CANDIDATES),
                                                   description="task -> the primitives it tries")
    recommend_tolerance: float = Field(0.05, ge=0.0, le=1.0,
                                       description="recommend the cheapest whose lower bound is within this of the best's")
    shard_trials: int = Field(100, ge=1, le=1_000_000, description="trials per dask task")
    primitives: dict[str, dict[str, Any]] = Field(default_factory=dict,
                                                  description="primitive -> overrides of its parameters")

    def content_fields(self) -> dict[str, Any]:
        """What shapes the trials: everything but the shard size, which changes no byte of them."""
        return self.model_dump(mode="json", exclude={"shard_trials"})

    def model_post_init(self, _context: Any) -> None:
        for task in self.candidates:
            if task not in TASKS:
                raise ValueError(f"actions.candidates.{task}: unknown task.{did_you_mean(task, TASKS.names())} "
                                 f"Known tasks: {', '.join(TASKS.names())}")


class EnrichParams(Section):
    """``enrich``: extra episodes drawn where the rare modes arise, until each has its minimum.

    A mode's images are its judged placements; the extra episodes' validation side is drawn
    with ``validation_share`` (:func:`stages.models.split.validation_mask`). Each round draws
    candidate episodes from the task's own sampler (a stream of its own), keeps each with an
    acceptance probability that favours the modes still short (:mod:`stages.modes.proposal`),
    never below ``min_acceptance``, and simulates ``round_episodes`` of them.
    """

    min_images_per_mode: int = Field(1000, ge=0, le=10_000_000, description="training images every mode should reach")
    min_validation_per_mode: int = Field(100, ge=0, le=10_000_000, description="validation images every mode should reach")
    max_episodes: int = Field(5000, ge=0, le=10_000_000, description="extra episodes per task at most (0: no enrichment)")
    validation_share: float = Field(0.1, gt=0.0, lt=1.0, description="share of the extra episodes held out for validation")
    round_episodes: int = Field(1000, ge=1, le=1_000_000, description="extra episodes simulated per round")
    candidates_per_round: int = Field(50_000, ge=100, le=100_000_000, description="candidates screened per round at most")
    min_acceptance: float = Field(0.01, gt=0.0, le=1.0, description="floor of the acceptance probability (bounds the weights)")
    strict: bool = Field(False, description="fail the stage when a mode misses its minimum")
    seed: int = Field(0, ge=0, description="seed of the proposal's classifier")
