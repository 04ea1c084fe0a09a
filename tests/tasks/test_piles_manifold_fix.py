"""A fix in stages.stiction.manifold met on pile data: an object on the edge of sliding.

The rest check and the directional programme use friction polygons turned differently
(both inscribed in the Coulomb cone). On a slope just under the friction angle the first
held the object and the second found even t = 0 infeasible, which raised a StageError
("stiction linear programme failed") and failed a whole shard of the perception stage.
Now such a direction breaks stiction at once: d(u) = 0, as for an object that cannot rest.
"""

from __future__ import annotations

import math

import numpy as np

from stages.stiction.manifold import ContactForce, StictionProblem, holds_at_rest, stiction_distance

MU = 0.5


def test_an_object_on_the_edge_of_sliding_breaks_free_instead_of_failing() -> None:
    slope = math.atan(0.99 * MU)  # inside the true cone, outside a polygon turned by pi/16
    normal = np.array([math.sin(slope), 0.0, math.cos(slope)])
    problem = StictionProblem(2.0, [0.0, 0.0, 0.0], (ContactForce(-0.1 * normal, normal, MU, "support"),))
    assert holds_at_rest(problem)
    down = np.array([math.cos(slope), 0.0, -math.sin(slope)])  # down the slope, along it
    side = np.cross(normal, down)
    turned = math.cos(math.radians(11.25)) * down + math.sin(math.radians(11.25)) * side
    assert stiction_distance(problem, turned) == 0.0
    # Straight down the slope the polygons agree: a small but positive force still holds.
    assert 0.0 < stiction_distance(problem, down) < 0.5
