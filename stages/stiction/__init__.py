"""Stiction labels for piles of heavy objects: the mathematics of thesis chapter 5 (SPEC B).

Plain functions, no I/O. Modules:

* :mod:`~stages.stiction.wrench`: rigid transforms, adjoints, ``W_a = Ad_{g_ab}^T W_b``.
* :mod:`~stages.stiction.directions`: Fibonacci sphere / circle extraction directions.
* :mod:`~stages.stiction.graph`: directed wrench graph and top-down net weights.
* :mod:`~stages.stiction.manifold`: Newtonian stiction manifold ``d(u)`` of one object.
* :mod:`~stages.stiction.gpis`: perturbed sampling and the Gaussian Process Implicit
  Surface with its extraction vector.
* :mod:`~stages.stiction.grasp`: manifold in a grasp frame and the viable extraction set.
* :mod:`~stages.stiction.probing`: failed extractions refine the GPIS; immovable objects.

Typical use::

    graph = WrenchGraph(bodies, contacts)
    problem = graph.problem("crate")
    samples = sample_manifold(problem, fibonacci_sphere(200), rng, sigma_mass=0.1,
                              sigma_mu=0.05, sigma_angle=0.05)
    vector = GPIS.fit(samples.points, samples.capped).extraction_vector()
"""

# Lazy exports (PEP 562): importing one submodule, e.g. stages.stiction.graph for the pile
# contact graph, does not pull in the GPIS's scikit-learn and SciPy optimisers (about 1.5 s).
_EXPORTS = {
    **dict.fromkeys(["fibonacci_sphere", "uniform_circle", "uniformity_ratio"], "directions"),
    **dict.fromkeys(["GPIS", "ExtractionVector", "ManifoldSamples", "perturb_problem", "sample_manifold"], "gpis"),
    **dict.fromkeys(["GROUND", "Body", "Contact", "WrenchGraph"], "graph"),
    **dict.fromkeys(["GraspLimits", "ViableSet", "grasp_in_com", "manifold_wrenches", "viable_extraction_set"], "grasp"),
    **dict.fromkeys(["GRAVITY", "ContactForce", "StictionProblem", "holds_at_rest", "stiction_distance", "stiction_distance_wrench", "stiction_distances"], "manifold"),
    **dict.fromkeys(["ProbeOutcome", "ProbeState", "propose", "record_failure"], "probing"),
    **dict.fromkeys(["adjoint", "adjoint_inverse", "invert_transform", "make_transform", "skew", "transform_wrenches", "validate_transform", "wrench"], "wrench"),
}

__all__ = [
    "GPIS", "GRAVITY", "GROUND", "Body", "Contact", "ContactForce", "ExtractionVector", "GraspLimits",
    "ManifoldSamples", "ProbeOutcome", "ProbeState", "StictionProblem", "ViableSet", "WrenchGraph",
    "adjoint", "adjoint_inverse", "fibonacci_sphere", "grasp_in_com", "holds_at_rest", "invert_transform",
    "make_transform", "manifold_wrenches", "perturb_problem", "propose", "record_failure", "sample_manifold", "skew",
    "stiction_distance", "stiction_distance_wrench", "stiction_distances", "transform_wrenches",
    "uniform_circle", "uniformity_ratio", "validate_transform", "viable_extraction_set", "wrench",
]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
