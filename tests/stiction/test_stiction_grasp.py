"""Grasp-frame manifold and viable extraction set (stages.stiction.grasp)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import ConfigError, InputError
from stages.stiction.directions import uniform_circle
from stages.stiction.grasp import GraspLimits, grasp_in_com, manifold_wrenches, viable_extraction_set
from stages.stiction.manifold import ContactForce, StictionProblem, stiction_distances
from stages.stiction.wrench import make_transform

OFFSET = make_transform(np.eye(3), [0.2, 0.0, 0.0])  # grasp 0.2 m along +x from the COM


def test_pure_force_at_the_com_gains_the_offset_torque() -> None:
    wrenches, finite = manifold_wrenches(np.array([[0.0, 0.0, 1.0]]), np.array([10.0]))
    assert finite.all() and np.allclose(wrenches, [[0, 0, 10, 0, 0, 0]])
    vs = viable_extraction_set(wrenches, OFFSET, GraspLimits(20.0, 5.0))
    assert np.allclose(vs.wrenches, [[0, 0, 10, 0, 2, 0]])  # (-0.2, 0, 0) x (0, 0, 10)
    assert vs.usage[0] == pytest.approx(0.5) and vs.max_scale[0] == pytest.approx(2.0)


def test_grasp_in_com_subtracts_the_com() -> None:
    pose = make_transform(np.eye(3), [1.2, 2.0, 0.5])
    assert np.allclose(grasp_in_com(pose, [1.0, 2.0, 0.5]), OFFSET)


def test_limits_decide_extractability() -> None:
    """A 2 kg object on the ground (mu = 0.5): planar manifold, smallest force 8.77 N."""
    problem = StictionProblem(2.0, [0.0, 0.0], (ContactForce([0, -0.1], [0, 1], 0.5, "support"),))
    dirs = uniform_circle(72)
    wrenches, finite = manifold_wrenches(dirs, stiction_distances(problem, dirs))
    assert (~finite).any()  # straight down never moves it
    strong = viable_extraction_set(wrenches, np.eye(4), GraspLimits(12.0, 1.0), finite)
    assert strong.extractable and strong.best is not None
    assert np.linalg.norm(strong.wrenches[strong.best, :3]) < 12.0
    assert not strong.viable[~finite].any()
    weak = viable_extraction_set(wrenches, np.eye(4), GraspLimits(8.0, 1.0), finite)
    assert not weak.extractable and weak.best is None and not weak.viable.any()
    # Grasped 0.2 m above the COM a pull costs 0.2 |f_x| N m. On the manifold
    # |f_x| + 0.5 f_z = 9.81 N, so |f_x| <= 2.5 N (0.5 N m) needs |f| >= 14.8 N > 14 N;
    # a 2.5 N m wrist allows the 8.77 N pull (f_x = 7.85 N, 1.57 N m).
    above = make_transform(np.eye(3), [0.0, 0.0, 0.2])
    assert not viable_extraction_set(wrenches, above, GraspLimits(14.0, 0.5), finite).extractable
    ok = viable_extraction_set(wrenches, above, GraspLimits(14.0, 2.5), finite)
    assert ok.extractable
    assert np.allclose(ok.wrenches[:, 4], -0.2 * ok.wrenches[:, 0])  # tau_y = -0.2 f_x


def test_bad_limits_and_poses_are_rejected() -> None:
    for kwargs, name in (({"max_force": 0.0, "max_torque": 1.0}, "max_force"),
                         ({"max_force": 1.0, "max_torque": -1.0}, "max_torque")):
        with pytest.raises(ConfigError, match=name):
            GraspLimits(**kwargs)
    wrenches, _ = manifold_wrenches(np.array([[0.0, 0.0, 1.0]]), np.array([10.0]))
    with pytest.raises(InputError, match="g_g2com"):
        viable_extraction_set(wrenches, np.diag([1.0, 1.0, -1.0, 1.0]), GraspLimits(1.0, 1.0))
