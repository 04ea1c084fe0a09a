"""Stiction labels of pile objects and their check by pull tests (SPEC B; thesis ch. 5).

Frames: forces are in N along the world axes (z up); the *COM frame* sits at an
object's centre of mass with world-aligned axes (SPEC B), so an extraction direction is
a world unit vector. The grasp frame (``grasp_*``) is the top grasp of
:func:`stages.piles.object_labels.top_grasp`. No column holds NaN or an infinity: where a
quantity does not exist the ``status`` says why and the documented stand-in is used.

``status`` (first that applies):

- ``no_contacts``: MuJoCo found no contact on the object at rest; it is labelled as
  standing on the thesis' unseen contact under its COM;
- ``cannot_rest``: the Newtonian model cannot hold it at rest (every distance 0);
- ``unbounded``: no sampled direction breaks stiction (the GPIS closest point lies at
  the cap); ``extraction_force_n`` and ``bound_n`` are then the cap, a finite
  stand-in for infinity;
- ``not_moved``: the pull test held at its largest force (``true_force_n`` is that
  force, a lower bound of the truth) — the bound failed;
- ``unstable`` / ``diverged``: the object moved with no force / the simulation blew up;
  ``true_force_n`` is 0 and the row counts in no bound statistic;
- ``ok``: everything above went through.

``measured_*``: the pull repeated as a robot would measure it, through a simulated wrist
force/torque sensor and the appendix A pipeline (:mod:`stages.tasks.piles.wrist`); only
for objects whose pull test moved them (``measured_status`` ``skipped`` and zeros
otherwise). The ideal columns (``true_*``) are the pull test's applied force.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

_I64, _F64, _STR, _BOOL = pa.int64(), pa.float64(), pa.string(), pa.bool_()

#: Outcomes of the wrist measurement (stages.tasks.piles.wrist).
MEASURED_STATUSES = ("moved", "not_moved", "skipped")
STATUSES = ("ok", "no_contacts", "cannot_rest", "unbounded", "not_moved", "unstable", "diverged")
#: Pull outcomes that measured a force the bound can be checked against.
CHECKED_PULLS = ("moved", "not_moved")


def _label_columns() -> tuple[Column, ...]:
    """The prediction columns shared by the truth-path and the perception-path tables."""
    return (
        Column("extraction_x", _F64, "", "unit extraction direction, world x (COM frame)"),
        Column("extraction_y", _F64, "", "unit extraction direction, world y"),
        Column("extraction_z", _F64, "", "unit extraction direction, world z (up)"),
        Column("extraction_force_n", _F64, "N", "magnitude of the extraction vector (closest GPIS point)"),
        Column("extraction_force_std_n", _F64, "N", "its standard deviation (GP posterior, delta method)"),
        Column("potential_variance", _F64, "", "GP posterior variance of the implicit potential there"),
        Column("bound_n", _F64, "N", "extraction_force_n + stiction.bound_sigmas * std (or the cap)"),
        Column("nominal_force_n", _F64, "N", "unperturbed Newtonian d(u) along the extraction direction"),
        Column("lift_force_n", _F64, "N", "unperturbed Newtonian d(+z): lifting straight up"),
        Column("capped_share", _F64, "", "share of manifold samples that never break stiction (capped)"),
        Column("net_weight_n", _F64, "N", "net weight in the wrench graph: own weight plus loads"),
        Column("n_supports", _I64, "", "wrench-graph edges from the object to its supports"),
        Column("n_loads", _I64, "", "wrench-graph edges from objects resting on it"),
        Column("extractable", _BOOL, "", "the viable extraction set at the top grasp is not empty"),
        Column("viable_share", _F64, "", "share of manifold rays with a viable wrench at the grasp"),
        Column("grasp_usage", _F64, "",
               "max(|f|/max_force, |tau|/max_torque) of the extraction wrench at the grasp (<= 1: within limits)"),
    )


STICTION_V2 = TableSchema(
    name="piles.stiction",
    version=2,
    doc="One row per object of every ok pile: predicted extraction vector, grasp viability and the pull test.",
    columns=(
        Column("episode", _I64, "", "episode (pile) index"),
        Column("object", _I64, "", "object index within the pile"),
        Column("shape", _STR, "", "box | beam | cylinder | pipe | crate"),
        Column("mass_kg", _F64, "kg", "true mass"),
        Column("mu", _F64, "", "the object's own friction coefficient"),
        Column("status", _STR, "", " | ".join(STATUSES) + " (module docstring)"),
        *_label_columns(),
        Column("grasp_x_m", _F64, "m", "top grasp origin, world x"),
        Column("grasp_y_m", _F64, "m", "top grasp origin, world y"),
        Column("grasp_z_m", _F64, "m", "top grasp origin, world z (top of the bounding box)"),
        Column("pull_status", _STR, "", "moved | not_moved | unstable | diverged (stages.tasks.piles.pull)"),
        Column("true_force_n", _F64, "N", "pull test: smallest force along the extraction direction that moved it"),
        Column("true_held_n", _F64, "N", "pull test: largest force that did not move it"),
        Column("pull_trials", _I64, "", "force levels tried"),
        Column("bound_held", _BOOL, "", "bound_n >= true_force_n (False when not_moved)"),
        Column("bound_ratio", _F64, "", "bound_n / true_force_n (0 where no force was measured)"),
        Column("nominal_held", _BOOL, "", "nominal_force_n >= true_force_n"),
        Column("measured_status", _STR, "", " | ".join(MEASURED_STATUSES) + " (stages.tasks.piles.wrist)"),
        Column("measured_force_n", _F64, "N",
               "wrist sensor through appendix A: force along the extraction direction when the object moved"),
        Column("measured_applied_n", _F64, "N", "the force the robot applied at that sample (ramp)"),
        Column("measured_torque_nm", _F64, "N m", "magnitude of the measured torque about the end-effector origin there"),
        Column("measured_error", _F64, "", "(measured_force_n - true_force_n) / true_force_n (0 when skipped)"),
        Column("measured_bound_held", _BOOL, "", "bound_n >= measured_force_n (False unless measured_status moved)"),
    ),
)

PERCEPTION_V1 = TableSchema(
    name="piles.perception",
    version=1,
    doc=("One row per object candidate singulated from a noisy depth image of an ok pile: its estimates, "
         "the labels computed from them, and their agreement with the simulation-truth labels."),
    columns=(
        Column("episode", _I64, "", "episode (pile) index"),
        Column("candidate", _I64, "", "candidate index within the image (by size, largest first)"),
        Column("status", _STR, "", "ok | no_match (no object owns most of its points) | unbounded | cannot_rest"),
        Column("matched_object", _I64, "", "object owning most of its points (ray-cast mask); -1 none"),
        Column("purity", _F64, "", "share of its points on the matched object"),
        Column("n_points", _I64, "", "points in the candidate"),
        Column("volume_m3", _F64, "m^3", "volume of the convex hull (points and their ground projection)"),
        Column("mass_kg", _F64, "kg", "estimated mass: volume times pile_perception.density_kg_m3"),
        Column("com_x_m", _F64, "m", "centre of volume (hull centroid), world x"),
        Column("com_y_m", _F64, "m", "centre of volume, world y"),
        Column("com_z_m", _F64, "m", "centre of volume, world z"),
        Column("neighbours", _I64, "", "candidates within pile_perception.adjacency_m"),
        *_label_columns(),
        Column("true_mass_kg", _F64, "kg", "matched object's true mass (0 if no match)"),
        Column("com_error_m", _F64, "m", "distance from the hull centroid to the true COM (0 if no match)"),
        Column("mean_point_error_m", _F64, "m",
               "distance from the mean of its points to the true COM: the estimate SPEC B warns against"),
        Column("true_extraction_force_n", _F64, "N", "truth-path extraction_force_n of the matched object (0 if none)"),
        Column("true_extractable", _BOOL, "", "truth-path extractable of the matched object"),
        Column("extractable_agrees", _BOOL, "", "extractable == true_extractable (False if no match)"),
    ),
)
