"""Stage unpack (stages.piles.unpack): tiny piles unpacked by the planner and the baselines, bad input."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest

from pipeline.errors import ConfigError, InputError
from pipeline.params import validate
from pipeline.runner import Shard, episode_rng
from schemas.unpack import UNPACK_PILES_V1, UNPACK_TRIES_V1
from stages.piles.params import StictionParams
from stages.piles.stiction import ok_piles
from stages.piles.unpack import probing_convergence, progress_curve, summarise, unpack_pile, unpack_shard
from stages.piles.unpack_params import UnpackParams
from stages.piles.unpack_strategies import _repeats
from stages.tasks import TASKS
from stages.tasks.physics import PhysicsParams

pytestmark = pytest.mark.sim
PHYSICS = PhysicsParams()
# Fewer directions than the default keep the planner's GPIS fits cheap here.
STICTION = StictionParams(directions=16)
UNPACK = UnpackParams(max_tries=12)


@pytest.fixture(scope="module")
def tiny_piles() -> list[tuple[dict, list[dict]]]:
    """Two ok piles of two and three objects."""
    task = TASKS.get("piles")
    piles = []
    for e, n in ((0, 2), (1, 3)):
        params = task.default_params().model_copy(update={"n_objects": (n, n)})
        result = task.simulate_episode(params, PHYSICS, e, episode_rng(0, "piles", e))
        assert result.episode["status"] == "ok"
        piles.append((result.episode, result.objects))
    return piles


def _finite(rows: list[dict]) -> None:
    bad = [(k, v) for r in rows for k, v in r.items() if isinstance(v, float) and not math.isfinite(v)]
    assert not bad, bad


def test_every_strategy_unpacks_a_tiny_pile_with_finite_rows(tiny_piles) -> None:
    tries, piles = unpack_shard(Shard(0, 0, len(tiny_piles)), tiny_piles, PHYSICS, STICTION, UNPACK, "piles")
    assert {p["strategy"] for p in piles} == {"planner", "top_first", "random"} and len(piles) == 6
    _finite(tries)
    _finite(piles)
    for p in piles:
        mine = [t for t in tries if t["episode"] == p["episode"] and t["strategy"] == p["strategy"]]
        assert p["tries"] == len(mine) and p["extracted"] == sum(t["success"] for t in mine)
        assert p["failed_tries"] == p["tries"] - p["extracted"] and p["immovable"] == p["n_objects"] - p["extracted"]
        assert p["status"] in ("cleared", "stuck", "max_tries")
        assert (p["status"] == "cleared") == (p["extracted"] == p["n_objects"])
        assert [t["try_index"] for t in mine] == list(range(len(mine)))
        assert len({t["object"] for t in mine if t["success"]}) == p["extracted"]  # each object out once
    for t in tries:
        assert t["force_n"] <= t["capability_n"] * (1 + 1e-9) and t["work_j"] >= 0.0
        assert abs(math.hypot(t["direction_x"], t["direction_y"], t["direction_z"]) - 1.0) < 1e-9
        if t["strategy"] != "planner":
            assert t["direction_z"] == 1.0 and t["force_n"] == t["capability_n"] and t["probe_count"] == 0
    table = pa.Table.from_pylist(tries, schema=UNPACK_TRIES_V1.arrow())
    summary = summarise(table, pa.Table.from_pylist(piles, schema=UNPACK_PILES_V1.arrow()))
    assert set(summary) >= {"piles", "planner", "top_first", "random"}
    curve = progress_curve(table, pa.Table.from_pylist(piles, schema=UNPACK_PILES_V1.arrow()), "planner")
    assert curve.column("extracted_mean").to_pylist()[0] == 0.0


def test_top_first_takes_the_highest_object_first(tiny_piles) -> None:
    episode, objects = tiny_piles[1]
    tries, _ = unpack_pile(episode, objects, "top_first", PHYSICS, STICTION, UNPACK, "piles")
    assert tries[0]["object"] == int(np.argmax([o["com_z_m"] for o in objects]))


def test_the_same_pile_gives_the_same_rows_in_any_shard(tiny_piles) -> None:
    together = unpack_shard(Shard(0, 0, 2), tiny_piles, PHYSICS, STICTION, UNPACK, "piles")
    alone = unpack_shard(Shard(1, 1, 2), tiny_piles, PHYSICS, STICTION, UNPACK, "piles")
    assert [t for t in together[0] if t["episode"] == 1] == alone[0]
    assert [p for p in together[1] if p["episode"] == 1] == alone[1]


def test_an_empty_pile_gets_a_status_and_no_nan(tiny_piles) -> None:
    episode, _ = tiny_piles[0]
    tries, pile = unpack_pile(episode, [], "planner", PHYSICS, STICTION, UNPACK, "piles")
    assert tries == [] and pile["status"] == "empty" and pile["work_j"] == 0.0 and pile["immovable"] == 0


def test_a_zero_mass_is_an_error_naming_it_before_any_pile(tiny_piles) -> None:
    task = TASKS.get("piles")
    episode, objects = tiny_piles[0]
    bad = [{**o, "mass_kg": 0.0} if o["object"] == 1 else o for o in objects]
    with pytest.raises(InputError, match="object 1: mass_kg = 0.0"):
        ok_piles(pa.Table.from_pylist([episode], schema=task.episode_schema.arrow()),
                 pa.Table.from_pylist(bad, schema=task.object_schema.arrow()))


@pytest.mark.parametrize("limit", [0.0, -5.0])
@pytest.mark.parametrize("key", ["max_force_n", "max_torque_nm"])
def test_a_grasp_limit_not_above_zero_is_an_error_naming_the_key(key, limit) -> None:
    with pytest.raises(ConfigError, match=f"grasp.{key}"):
        validate(StictionParams, {"grasp": {key: limit}}, source="params.yaml: stiction")


def test_unpack_params_reject_repeated_strategies_and_zero_probes() -> None:
    with pytest.raises(ConfigError, match="strategies"):
        validate(UnpackParams, {"strategies": ["planner", "planner"]})
    with pytest.raises(ConfigError, match="max_probes"):
        validate(UnpackParams, {"max_probes": 0})


def test_probing_convergence_counts_objects_extracted_within_three_probes() -> None:
    def row(e, o, ok, probes):
        return {"episode": e, "object": o, "success": ok, "probe_count": probes}

    rows = [row(0, 0, False, 0), row(0, 0, True, 1),  # converged after one probe
            row(0, 1, False, 0), *(row(0, 1, False, k) for k in (1, 2, 3)), row(0, 1, True, 4),  # four: too slow
            row(0, 2, True, 0)]  # no failed try: not counted
    out = probing_convergence(rows)
    assert out == {"objects_with_failed_try": 2, "extracted_within_3_probes": 1, "share_within_3_probes": 0.5}


def test_a_try_that_repeats_a_failed_one_is_not_made() -> None:
    up, tilted = np.array([0.0, 0.0, 1.0]), np.array([0.0, math.sin(0.3), math.cos(0.3)])  # 17 degrees apart
    failed = [(up, 150.0)]
    assert _repeats(failed, up, 150.0, UNPACK) and _repeats(failed, up, 100.0, UNPACK)
    assert not _repeats(failed, up, 160.0, UNPACK)  # more force: a new try
    assert not _repeats(failed, tilted, 150.0, UNPACK)  # another direction: a new try
