"""Parameters of the placement stages: the ``simulate`` and ``features`` sections of ``params.yaml``."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from pipeline.params import Section
from stages.tasks.physics import PhysicsParams


class SimulateParams(Section):
    """``simulate``: seeding, sharding and physics shared by every task."""

    seed: int = Field(0, ge=0, le=2**63 - 1, description="global seed; episodes draw from (seed, task, index)")
    shard_episodes: int = Field(250, ge=1, le=1_000_000, description="episodes per shard (one MCAP file each)")
    max_failure_share: float = Field(
        0.05, ge=0.0, le=1.0, description="fail the stage when more episodes than this share end not 'ok'"
    )
    physics: PhysicsParams = PhysicsParams()

    def content_fields(self) -> dict[str, Any]:
        """What shapes the data: everything but the shard size, which changes no byte of the tables."""
        return self.model_dump(mode="json", exclude={"shard_episodes"})


class FeaturesParams(Section):
    """``features``: the instructor's success rule."""

    bounds_tolerance_m: float = Field(
        2e-3, ge=0.0, le=0.05, description="slack of the 'inside the container' test (soft contacts)"
    )
