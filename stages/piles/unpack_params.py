"""Parameters of the ``unpack`` stage: the ``unpack`` section of ``params.yaml``.

The grasp limits themselves are ``stiction.grasp`` (:class:`stages.piles.params.GraspParams`,
both > 0 by validation) and the manifold, GPIS and bound settings are the rest of the
``stiction`` section: the planner unpacks with the labels the ``stiction`` stage gives.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from pipeline.params import Section

Strategy = Literal["planner", "top_first", "random"]
STRATEGIES: tuple[Strategy, ...] = ("planner", "top_first", "random")


class UnpackParams(Section):
    """``unpack`` in ``params.yaml`` (SI units)."""

    seed: int = Field(0, ge=0, le=2**63 - 1, description="pile e, strategy s draws from (seed, '<task>.unpack.<s>', e)")
    shard_piles: int = Field(10, ge=1, le=100_000, description="piles per dask task (changes no table byte)")
    strategies: tuple[Strategy, ...] = STRATEGIES
    max_probes: int = Field(5, ge=1, le=100, description="failed tries on one object before it counts as immovable")
    max_tries: int = Field(60, ge=1, le=10_000, description="tries per pile and strategy at most")
    settle_s: float = Field(1.0, gt=0.0, le=30.0, description="the pile settles this long after each extraction (s)")
    rest_speed_m_s: float = Field(1e-3, gt=0.0, le=1.0, description="settling stops early below this body speed (m/s)")
    repeat_deg: float = Field(10.0, ge=0.0, le=180.0, description="a try this close to a failed one, with no more force, is not made")
    probe_margin: float = Field(0.05, ge=0.0, le=1.0, description="a failed try's sample sits this far beyond its force")

    @field_validator("strategies")
    @classmethod
    def _distinct(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        if not value or len(set(value)) != len(value):
            raise ValueError(f"expected distinct strategies out of {', '.join(STRATEGIES)}, got {list(value)}")
        return value
