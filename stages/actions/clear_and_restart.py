"""``clear_and_restart``: clear the workspace, rebuild the scene as it was before the
release and make a fresh attempt: the judged object released again with the task's own
release perturbation.

The other objects go back to their poses at the release (the task's
``scene_before_release`` rows: for stacking, the settled stack), at rest; the judged
object is released by the task's ``release_again`` hook, then everything settles. Its
success rate is the task's success rate on the same scene (the same stack and box
types), not on a fresh draw of the whole episode.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from stages.actions.base import PRIMITIVES, ActionOutcome, ActionParams, ActionScene, Primitive
from stages.tasks.physics import pose_at_rest


class ClearAndRestartParams(ActionParams):
    """``actions.primitives.clear_and_restart``."""

    cost_s: float = Field(60.0, ge=0.0, le=3600.0,
                          description="effort: clear the workspace, rebuild the scene and place again (s)")


def clear_and_restart(scene: ActionScene, params: ClearAndRestartParams, rng: np.random.Generator) -> ActionOutcome:
    """Pose every object as before the release, release the judged one afresh, settle.

    Draws only what the task's ``release_again`` draws.
    """
    task, model, data = scene.task, scene.model, scene.data
    pose_at_rest(model, data, task.scene_before_release(scene.objects))
    data.qvel[:] = 0.0
    sampled, fall_s = task.release_again(model, data, scene.objects, scene.judged, scene.task_params, rng)
    return ActionOutcome(scene.settle(min_time_s=fall_s), sampled)


PRIMITIVES.add("clear_and_restart", Primitive(
    "clear_and_restart", ClearAndRestartParams, clear_and_restart,
    "the scene rebuilt as before the release and the object released afresh (a new attempt)",
    hooks=("scene_before_release", "release_again")))
