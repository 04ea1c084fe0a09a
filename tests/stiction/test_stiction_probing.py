"""Proprioceptive probing (stages.stiction.probing)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import ConfigError, InputError
from stages.stiction.directions import uniform_circle
from stages.stiction.gpis import sample_manifold
from stages.stiction.manifold import GRAVITY, ContactForce, StictionProblem
from stages.stiction.probing import ProbeState, propose, record_failure

MIN_PULL = 0.5 * 2 * GRAVITY / math.sqrt(1.25)  # 8.7743 N for 2 kg, mu = 0.5


@pytest.fixture(scope="module")
def samples():
    problem = StictionProblem(2.0, [0.0, 0.0], (ContactForce([0, -0.1], [0, 1], 0.5, "support"),))
    return sample_manifold(problem, uniform_circle(48), np.random.default_rng(0))


def test_everything_beyond_the_limit_is_immovable_at_once(samples) -> None:
    outcome = propose(ProbeState.from_samples(samples, force_limit=0.5 * MIN_PULL))
    assert outcome.status == "immovable"
    assert outcome.extraction.magnitude == pytest.approx(MIN_PULL, rel=0.01)


def test_failed_attempts_lead_to_immovable(samples) -> None:
    """The arm can pull 20 % above the smallest pull; every attempt exerts the full limit and
    fails (the object is stuck by something unseen), so probing must give up."""
    state = ProbeState.from_samples(samples, force_limit=1.2 * MIN_PULL)
    first = propose(state)
    assert first.status == "propose" and first.extraction.magnitude == pytest.approx(MIN_PULL, rel=0.01)
    outcome = first
    for _ in range(40):
        state = record_failure(state, outcome.extraction.direction, state.force_limit)
        outcome = propose(state)
        if outcome.status == "immovable":
            break
        assert outcome.extraction.magnitude <= state.force_limit
    assert outcome.status == "immovable" and state.failures < 40
    assert outcome.extraction.magnitude > state.force_limit


def test_record_failure_replaces_contradicted_samples(samples) -> None:
    state = ProbeState.from_samples(samples, force_limit=100.0, noise=1e-4)  # exact samples
    up = np.array([0.0, 1.0])  # lifting needs 19.62 N; say 25 N was exerted in vain
    narrow = record_failure(state, up, 25.0, margin=0.0, cone_angle=0.01)
    assert narrow.failures == 1 and len(narrow.points) == len(state.points)  # one dropped, one added
    assert np.allclose(narrow.points[-1], [0.0, 25.0]) and not narrow.capped[-1]
    assert state.failures == 0  # the input state is unchanged
    # The default cone (1.5 sample spacings, 11.25 deg) also drops the neighbours at +-7.5 deg.
    new = record_failure(state, up, 25.0)
    assert len(new.points) == len(state.points) - 2
    assert np.allclose(new.points[-1], [0.0, 26.25])  # 5 % margin beyond what was exerted
    before = propose(state).gpis.ray_root(up)
    assert before == pytest.approx(19.62, rel=0.03)  # the GP rounds the apex of the V-shaped manifold
    assert propose(new).gpis.ray_root(up) == pytest.approx(26.25, rel=0.03)


def test_probing_rejects_bad_arguments(samples) -> None:
    with pytest.raises(ConfigError, match="force_limit"):
        ProbeState.from_samples(samples, force_limit=0.0)
    state = ProbeState.from_samples(samples, force_limit=10.0)
    with pytest.raises(InputError, match="max_exerted"):
        record_failure(state, [1.0, 0.0], -1.0)
    with pytest.raises(InputError, match="direction"):
        record_failure(state, [0.0, 0.0], 5.0)
