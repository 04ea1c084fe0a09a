"""Stage ``enrich`` and its proposal: importance weights that give back the nominal shares,
extra episodes that favour the rare mode, the same bytes whatever the worker count, the
nominal dataset untouched, the downstream stages reading the extra episodes, and bad
params or an unreachable mode named before or instead of looping."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.artefacts import read_parquet
from pipeline.paths import TaskPaths
from pipeline.runner import ENRICHED_FIRST_EPISODE
from schemas.modes import ENRICH_PROPOSAL_V1, MODES_V1
from stages.models.split import validation_mask
from stages.modes import proposal
from stages.modes.enrich_summary import read_summary
from tests.conftest import write_params

TASK = "cuboid_placement_single"
SMALL = ("--set", "enrich.min_images_per_mode=25", "--set", "enrich.min_validation_per_mode=3",
         "--set", "enrich.max_episodes=60", "--set", "enrich.round_episodes=30",
         "--set", "enrich.candidates_per_round=3000", "--set", "enrich.min_acceptance=0.05")


def test_rejection_sampling_weights_give_back_the_nominal_share():
    """Draws x ~ U[0, 1] kept with a(x), weighted Z / a(x): the share of x < 0.05 comes back
    (5 %) although the kept draws hold many times that."""
    rng = np.random.default_rng(0)
    x = rng.random(200_000)
    a = proposal.acceptance(np.where(x < 0.05, 1.0, 0.0), reference=1.0, floor=0.05)
    kept = rng.random(len(x)) < a
    weights = a.mean() / a[kept]
    modes = np.where(x[kept] < 0.05, "rare", "common")
    assert (modes == "rare").mean() > 0.4  # the proposal favours the rare region ...
    share, (low, high), n_eff = proposal.weighted_share(modes.tolist(), weights, "rare")
    assert low <= 0.05 <= high and abs(share - 0.05) < 0.005  # ... and the weights undo it
    assert n_eff < kept.sum()


def test_acceptance_is_clipped_to_its_floor_and_one():
    a = proposal.acceptance(np.array([0.0, 0.5, 2.0, 10.0]), reference=2.0, floor=0.1)
    assert a.tolist() == [0.1, 0.25, 1.0, 1.0]
    assert proposal.acceptance(np.array([3.0]), reference=0.0, floor=0.2).tolist() == [0.2]


def test_new_failures_take_the_nearest_modes_key_within_eps():
    z = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0], [9.0, 9.0]])
    modes = ["a", "a", "b", "noise"]
    new = np.array([[0.05, 0.02], [5.2, 5.0], [9.0, 9.1], [2.5, 2.5]])
    assert proposal.assign_modes(z, modes, 0.5, new) == ["a", "b", "noise", "noise"]


def test_extra_episodes_have_a_validation_share_of_their_own():
    nominal = np.arange(20_000)
    extra = ENRICHED_FIRST_EPISODE + np.arange(20_000)
    assert abs(validation_mask(nominal, 0.05, 0, 0.2).mean() - 0.05) < 0.01
    assert abs(validation_mask(extra, 0.05, 0, 0.2).mean() - 0.2) < 0.01
    assert validation_mask(nominal, 0.05, 0, 0.2).tolist() == validation_mask(nominal, 0.05, 0).tolist()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """300 single-cuboid episodes dropped near the container: both thesis modes, one rare."""
    from cli.main import main

    root = tmp_path_factory.mktemp("enrich")
    params = write_params(root)
    import yaml

    data = yaml.safe_load(params.read_text())
    data["tasks"][TASK].update({"episodes": 300, "drop_offset_widths": 1.0})
    params.write_text(yaml.safe_dump(data, sort_keys=False))
    for stage, extra in (("simulate", ("--workers", "0")), ("features", ()), ("modes", ("--set", "modes.min_samples=[5, 10]"))):
        assert main(["run", stage, "--task", TASK, "--root", str(root), *extra]) == 0
    return TaskPaths(root, TASK)


@pytest.mark.sim
def test_enrich_favours_the_rare_mode_with_the_same_bytes_on_any_worker_count(tiny, outcome, capsys, monkeypatch):
    nominal_bytes = {p.name: p.read_bytes() for p in tiny.episodes_dir.iterdir()}
    assert outcome("run", "enrich", "--task", TASK, "--root", tiny.root, "--workers", "0", *SMALL) == 0
    files = sorted(p.name for p in tiny.enriched_dir.iterdir())
    one = {name: (tiny.enriched_dir / name).read_bytes() for name in files}
    assert outcome("run", "enrich", "--task", TASK, "--root", tiny.root, "--workers", "2", *SMALL) == 0
    assert {name: (tiny.enriched_dir / name).read_bytes() for name in files} == one
    assert {p.name: p.read_bytes() for p in tiny.episodes_dir.iterdir()} == nominal_bytes  # nominal untouched

    summary = read_summary(tiny.enriched_dir / "summary.json")
    prop = read_parquet(tiny.enriched_dir / "proposal.parquet", ENRICH_PROPOSAL_V1).to_pylist()
    extra_modes = read_parquet(tiny.enriched_dir / "modes.parquet", MODES_V1).to_pylist()
    nominal_modes = read_parquet(tiny.modes_dir / "modes.parquet", MODES_V1).column("mode").to_pylist()
    assert 0 < summary["extra_episodes"] == len(prop) <= 60
    assert all(r["episode"] == ENRICHED_FIRST_EPISODE + r["candidate"] for r in prop)
    for r in prop:
        assert 0.05 <= r["acceptance"] <= 1.0
        assert r["importance_weight"] == pytest.approx(r["mean_acceptance"] / r["acceptance"])
        assert r["proposal_ratio"] == pytest.approx(1 / r["importance_weight"])
    assert {r["episode"] for r in extra_modes} <= {r["episode"] for r in prop}
    keys = [m["key"] for m in json.loads((tiny.modes_dir / "modes.json").read_text())["modes"]]
    assert {r["mode"] for r in extra_modes} <= {*keys, "success", "noise"}
    # the modes the first round favours are twice as frequent among the extra placements
    favoured = summary["rounds"][0]["favoured"]
    assert favoured and all(summary["modes"][m]["nominal_share"] < 0.1 for m in favoured)
    extra_share = sum(summary["modes"][m]["extra"] for m in favoured) / summary["extra_placements"]
    assert extra_share > 2 * sum(summary["modes"][m]["nominal_share"] for m in favoured)
    for mode, row in summary["modes"].items():
        assert row["train"] + row["validation"] == nominal_modes.count(mode) + row["extra"]
    assert all(r["agrees"] for r in summary["modes"].values())

    monkeypatch.setenv("COLUMNS", "250")
    capsys.readouterr()
    assert outcome("modes", TASK, "--root", tiny.root) == 0
    out = capsys.readouterr().out
    assert "share enriched" in out and f"{summary['extra_episodes']} extra episodes" in out

    # render reads the extra episodes beside the nominal ones
    assert outcome("run", "render", "--task", TASK, "--root", tiny.root, "--workers", "0") == 0
    rendered = {e for f in sorted(tiny.depth_dir.glob("frames-*.parquet"))
                for e in pq.read_table(f, columns=["episode"]).column("episode").to_pylist()}
    assert {r["episode"] for r in prop} <= rendered


@pytest.mark.sim
def test_a_mode_out_of_reach_is_named_and_strict_fails(tiny, outcome, capsys):
    tight = (*SMALL, "--set", "enrich.max_episodes=3", "--set", "enrich.round_episodes=3")
    assert outcome("run", "enrich", "--task", TASK, "--root", tiny.root, "--workers", "0", *tight) == 0
    out = capsys.readouterr()
    assert "short of the minimum" in out.err
    before = (tiny.enriched_dir / "summary.json").read_bytes()
    assert outcome("run", "enrich", "--task", TASK, "--root", tiny.root, "--workers", "0", *tight,
                   "--set", "enrich.strict=true") != 0
    err = capsys.readouterr().err
    assert "enrich.strict" in err and "training" in err and "Traceback" not in err
    assert (tiny.enriched_dir / "summary.json").read_bytes() == before  # nothing half-written


@pytest.mark.parametrize("key, value", [("enrich.validation_share", "1.5"), ("enrich.max_episodes", "-1"),
                                        ("enrich.min_acceptance", "0"), ("enrich.round_episodes", "0")])
def test_out_of_range_enrich_values_fail_naming_the_key(tiny_root, outcome, capsys, key, value):
    assert outcome("run", "enrich", "--task", TASK, "--root", tiny_root, "--set", f"{key}={value}") != 0
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err
