"""Corrective-action primitives: what a robot could do after a failed placement.

One module per primitive, each registering itself with :data:`PRIMITIVES` when this
package imports it: :mod:`~stages.actions.no_action`,
:mod:`~stages.actions.push_towards_centre`, :mod:`~stages.actions.regrasp_and_place`,
:mod:`~stages.actions.clear_and_restart`, :mod:`~stages.actions.press_down`.
The interface is :mod:`stages.actions.base`; a trial (act, settle, judge by the task's
own rule) is :mod:`stages.actions.trial`; the checks of the primitives' params and a
task's candidates, :mod:`stages.actions.checks`. The stage that measures them per mode is
``actions`` (:mod:`stages.modes.actions`).
"""

from stages.actions import clear_and_restart, no_action, press_down, push_towards_centre, regrasp_and_place
from stages.actions.base import PRIMITIVES, ActionOutcome, ActionParams, ActionScene, Primitive

MODULES = (no_action, push_towards_centre, regrasp_and_place, clear_and_restart, press_down)

__all__ = ["MODULES", "PRIMITIVES", "ActionOutcome", "ActionParams", "ActionScene", "Primitive"]
