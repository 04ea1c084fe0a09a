"""``no_action``: leave the scene as it is and let it settle again (the baseline)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from stages.actions.base import PRIMITIVES, ActionOutcome, ActionParams, ActionScene, Primitive


class NoActionParams(ActionParams):
    """``actions.primitives.no_action``."""

    cost_s: float = Field(0.0, ge=0.0, le=3600.0, description="effort of doing nothing (s)")


def no_action(scene: ActionScene, params: NoActionParams, rng: np.random.Generator) -> ActionOutcome:
    """Settle the scene as it is; draws nothing from ``rng``."""
    return ActionOutcome(scene.settle())


PRIMITIVES.add("no_action", Primitive("no_action", NoActionParams, no_action, "settle again as is (the baseline)"))
