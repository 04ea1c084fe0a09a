"""Contacts at rest -> wrench-graph edges (stages.tasks.piles.contacts) on hand-built scenes."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from stages.stiction.graph import GROUND, WrenchGraph
from stages.stiction.manifold import GRAVITY, stiction_distance
from stages.tasks.physics import PhysicsParams
from stages.tasks.piles.contacts import PairContact, _break_cycles, graph_inputs, pair_contacts
from stages.tasks.piles.shapes import object_from_row
from stages.tasks.piles.task import build_model

pytestmark = pytest.mark.sim


def box(size, mass, mu=0.5) -> dict:
    return {"shape": "box", "size_x_m": size[0], "size_y_m": size[1], "size_z_m": size[2], "wall_m": 0.0,
            "mu": mu, "mass_kg": mass}


def scene(rows: list[dict], poses: list[tuple[float, float, float]], ground_mu: float = 0.5, settle_s: float = 0.5):
    """Objects at the given positions (identity orientation), settled for ``settle_s``."""
    model, data = build_model([object_from_row(r) for r in rows], ground_mu, PhysicsParams(), 0.01)
    for i, pos in enumerate(poses):
        a = model.jnt_qposadr[model.body_jntadr[model.body(f"o{i}").id]]
        data.qpos[a : a + 7] = (*pos, 1.0, 0.0, 0.0, 0.0)
    for _ in range(int(settle_s / model.opt.timestep)):
        mujoco.mj_step(model, data)
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    return model, data


def test_a_stack_gives_edges_up_to_down_and_net_weights() -> None:
    """A 2 kg box on a 4 kg box on the ground: edges o1 -> o0 -> ground, vertical normals."""
    model, data = scene([box((0.3, 0.3, 0.2), 4.0), box((0.2, 0.2, 0.2), 2.0)], [(0, 0, 0.1), (0, 0, 0.3)])
    edges, dropped = pair_contacts(model, data, 2)
    assert dropped == 0
    assert [(e.upper, e.lower) for e in edges] == [(0, -1), (1, 0)]
    for e in edges:
        assert np.allclose(e.normal, [0, 0, 1], atol=1e-3) and e.points == 4
        assert e.mu == pytest.approx(0.5)
    assert edges[1].force_n == pytest.approx(2.0 * GRAVITY, rel=0.02)  # MuJoCo carries the top box
    bodies, contacts, _ = graph_inputs(model, data, 2)
    graph = WrenchGraph(bodies, contacts)
    assert graph.net_weights()["o0"] == pytest.approx(6.0 * GRAVITY, rel=1e-3)
    # The bottom box slides under the friction of both weights; lifting takes both.
    problem = graph.problem("o0")
    assert stiction_distance(problem, [1, 0, 0]) == pytest.approx(0.5 * 6.0 * GRAVITY, rel=1e-3)
    assert stiction_distance(problem, [0, 0, 1]) == pytest.approx(6.0 * GRAVITY, rel=1e-3)


def test_friction_of_a_pair_is_mujocos_larger_coefficient() -> None:
    model, data = scene([box((0.3, 0.3, 0.2), 4.0, mu=0.3), box((0.2, 0.2, 0.2), 2.0, mu=0.7)],
                        [(0, 0, 0.1), (0, 0, 0.3)], ground_mu=0.4)
    edges, _ = pair_contacts(model, data, 2)
    assert [round(e.mu, 6) for e in edges] == [0.4, 0.7]


def test_near_neighbours_become_edges_only_when_asked() -> None:
    """Two boxes on the ground 6 mm apart do not touch; within near_m they are a side edge."""
    model, data = scene([box((0.2, 0.2, 0.2), 3.0), box((0.2, 0.2, 0.3), 3.0)], [(0, 0, 0.1), (0.206, 0, 0.15)])
    touching, _ = pair_contacts(model, data, 2)
    assert sorted((e.upper, e.lower) for e in touching) == [(0, -1), (1, -1)]
    near, _ = pair_contacts(model, data, 2, near_m=0.01)
    side = [e for e in near if e.lower >= 0]
    assert len(side) == 1 and (side[0].upper, side[0].lower) == (1, 0)  # the higher COM rests on the lower
    assert abs(side[0].normal[2]) < 1e-6 and side[0].normal[0] > 0.99 and side[0].force_n == 0.0
    assert model.geom_margin.max() == 0.0  # the probe restored the margins


def test_an_object_without_contacts_stands_on_the_unseen_support() -> None:
    model, data = scene([box((0.2, 0.2, 0.2), 3.0)], [(0, 0, 1.0)], settle_s=0.0)
    bodies, contacts, _ = graph_inputs(model, data, 1, near_m=0.01)
    assert contacts == []
    graph = WrenchGraph(bodies, contacts)
    (unseen,) = graph.contacts
    assert unseen.unseen and unseen.lower == GROUND


def test_a_cycle_of_supports_is_broken_at_its_most_horizontal_edge() -> None:
    up, tilted, flat = np.array([0, 0, 1.0]), np.array([0.6, 0, 0.8]), np.array([1.0, 0, 0.0])
    edges = [PairContact(0, 1, np.zeros(3), up, 0.5, 1.0, 1), PairContact(1, 2, np.zeros(3), tilted, 0.5, 1.0, 1),
             PairContact(2, 0, np.zeros(3), flat, 0.5, 1.0, 1), PairContact(0, -1, np.zeros(3), up, 0.5, 1.0, 1)]
    kept, dropped = _break_cycles(edges)
    assert dropped == 1 and [(e.upper, e.lower) for e in kept] == [(0, 1), (1, 2), (0, -1)]
    assert math.isclose(kept[1].normal[2], 0.8)
