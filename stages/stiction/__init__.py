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

Typical use (each name from its module)::

    graph = WrenchGraph(bodies, contacts)
    problem = graph.problem("crate")
    samples = sample_manifold(problem, fibonacci_sphere(200), rng, sigma_mass=0.1,
                              sigma_mu=0.05, sigma_angle=0.05)
    vector = GPIS.fit(samples.points, samples.capped).extraction_vector()
"""
