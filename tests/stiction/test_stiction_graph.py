"""Directed wrench graph and top-down net weights (stages.stiction.graph)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError, InputError
from stages.stiction.graph import GROUND, Body, Contact, WrenchGraph
from stages.stiction.manifold import GRAVITY, stiction_distance

G = GRAVITY
UP = [0.0, 1.0]


def test_stack_net_weights_accumulate_top_down() -> None:
    """1 kg on 2 kg on 3 kg on the ground: 9.81, 29.43, 58.86 N."""
    bodies = [Body("bottom", 3.0, [0, 0.1]), Body("mid", 2.0, [0, 0.3]), Body("top", 1.0, [0, 0.5])]
    contacts = [Contact("top", "mid", [0, 0.4], UP, 0.5), Contact("mid", "bottom", [0, 0.2], UP, 0.5),
                Contact("bottom", GROUND, [0, 0.0], UP, 0.5)]
    graph = WrenchGraph(bodies, contacts)
    assert graph.order() == ["top", "mid", "bottom"]
    w = graph.net_weights()
    assert w == pytest.approx({"top": 1 * G, "mid": 3 * G, "bottom": 6 * G})
    # Each resting object rides on its single support: a carried load of its net weight.
    (carried,) = [c for c in graph.problem("mid").contacts if c.kind == "carried"]
    assert carried.magnitude == pytest.approx(G) and np.allclose(carried.normal, [0, -1])
    assert stiction_distance(graph.problem("bottom"), [0, 1]) == pytest.approx(6 * G)


@pytest.mark.parametrize(("sharing", "left", "right"), [
    ("lever", 0.75 * G, 0.25 * G),  # supports 0.1 m and 0.3 m from the COM: shares 3:1
    ("equal", 0.5 * G, 0.5 * G),
    ("full", G, G),
])
def test_load_sharing_rules(sharing: str, left: float, right: float) -> None:
    bodies = [Body("a", 1.0, [-0.1, 0.1]), Body("b", 1.0, [0.3, 0.1]), Body("plank", 1.0, [0.0, 0.25])]
    contacts = [Contact("plank", "a", [-0.1, 0.2], UP, 0.4), Contact("plank", "b", [0.3, 0.2], UP, 0.4),
                Contact("a", GROUND, [-0.1, 0.0], UP, 0.5), Contact("b", GROUND, [0.3, 0.0], UP, 0.5)]
    graph = WrenchGraph(bodies, contacts, sharing=sharing)  # type: ignore[arg-type]
    normals = graph.normal_forces()
    assert normals[0] == pytest.approx(left) and normals[1] == pytest.approx(right)
    assert graph.net_weights()["a"] == pytest.approx(G + left)
    # The plank rests on two objects, so it is a (sliding) load on each: lift a = its weight
    # plus the plank's share; slide a = ground friction of both plus the plank's friction.
    problem = graph.problem("a")
    assert [c.kind for c in problem.contacts] == ["support", "load"]
    assert stiction_distance(problem, [0, 1]) == pytest.approx(G + left)
    assert stiction_distance(problem, [1, 0]) == pytest.approx(0.5 * (G + left) + 0.4 * left)


def test_leaning_loads_pass_down_their_vertical_part() -> None:
    """Thesis fig. 5.3 built as a graph: a 1 kg object leans on the 2 kg one (normal
    (-0.6, 0.8) out of it) and stands on the ground 0.2 m further out; the lever rule
    gives the contacts (0.1 m and 0.1 m from its COM) half each, 4.905 N, and the central
    object receives 0.8 * 4.905 = 3.924 N from each of the two."""
    bodies = [Body("c", 2.0, [0, 0.1]), Body("l", 1.0, [-0.2, 0.25]), Body("r", 1.0, [0.2, 0.25])]
    contacts = [Contact("c", GROUND, [0, 0], UP, 0.5),
                Contact("l", "c", [-0.1, 0.2], [-0.6, 0.8], 0.5), Contact("l", GROUND, [-0.3, 0], UP, 0.5),
                Contact("r", "c", [0.1, 0.2], [0.6, 0.8], 0.5), Contact("r", GROUND, [0.3, 0], UP, 0.5)]
    graph = WrenchGraph(bodies, contacts)
    assert graph.net_weights()["c"] == pytest.approx(2 * G + 2 * 0.8 * 0.5 * G)
    problem = graph.problem("c")
    # Lift: own weight + each load's (0.8 + 0.5 * 0.6) * 4.905 N.
    assert stiction_distance(problem, [0, 1]) == pytest.approx(2 * G + 2 * 1.1 * 0.5 * G)


def test_unsupported_object_stands_on_an_unseen_contact_under_its_com() -> None:
    graph = WrenchGraph([Body("lone", 4.0, [1.0, 2.0, 0.3])], [], unseen_mu=0.6)
    (contact,) = graph.contacts
    assert contact.unseen and contact.lower == GROUND and np.allclose(contact.point, [1.0, 2.0, 0.3])
    problem = graph.problem("lone")
    assert stiction_distance(problem, [0, 0, 1]) == pytest.approx(4 * G)
    assert stiction_distance(problem, [0, 1, 0]) == pytest.approx(0.6 * 4 * G)


def test_graph_input_errors_name_the_culprit() -> None:
    with pytest.raises(InputError, match="mass of body 'x'.*-2"):
        Body("x", -2.0, [0, 0])
    with pytest.raises(InputError, match="mu"):
        Contact("a", GROUND, [0, 0], UP, -0.5)
    with pytest.raises(InputError, match="points down"):
        Contact("a", GROUND, [0, 0], [0, -1], 0.5)
    with pytest.raises(InputError, match="unknown body 'ghost'"):
        WrenchGraph([Body("a", 1.0, [0, 0])], [Contact("a", "ghost", [0, 0], UP, 0.5)])
    with pytest.raises(InputError, match="cycle"):
        WrenchGraph([Body("a", 1.0, [0, 0]), Body("b", 1.0, [0, 0])],
                    [Contact("a", "b", [0, 0], UP, 0.5), Contact("b", "a", [0, 0], UP, 0.5)])
    with pytest.raises(InputError, match="duplicate"):
        WrenchGraph([Body("a", 1.0, [0, 0]), Body("a", 1.0, [0, 0])], [])
    with pytest.raises(ConfigError, match="sharing"):
        WrenchGraph([Body("a", 1.0, [0, 0])], [], sharing="magic")  # type: ignore[arg-type]
