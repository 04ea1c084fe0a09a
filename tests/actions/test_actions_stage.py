"""Stage ``actions`` on a tiny cuboid dataset: the same bytes in-process and on a two-process
LocalCluster, a summary whose rates and Wilson intervals follow from the trials, draws
that stay put as the data grows, and bad params that stop it before any work."""

from __future__ import annotations

import json
import math
import shutil

import pyarrow.parquet as pq
import pytest

from pipeline.artefacts import read_parquet
from pipeline.paths import TaskPaths
from schemas.actions import ACTION_TRIALS_V1
from stages.modes.action_summary import read_summary, recommend, wilson
from stages.modes.actions import draw
from tests.conftest import write_params

TASK = "cuboid_placement"
SMALL = ("--set", "actions.episodes_per_mode=3", "--set", "actions.trials=2")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """60 episodes dropped close to the container, their features and modes (both thesis modes)."""
    from cli.main import main

    root = tmp_path_factory.mktemp("actions")
    write_params(root, episodes=60, drop_offset_widths=0.75)
    for stage, extra in (("simulate", ("--workers", "0")), ("features", ()), ("modes", ("--set", "modes.min_samples=[5, 10]"))):
        assert main(["run", stage, "--task", TASK, "--root", str(root), *extra]) == 0
    return TaskPaths(root, TASK)


@pytest.mark.sim
def test_the_trials_are_the_same_bytes_in_process_and_on_two_workers(tiny, outcome, capsys, monkeypatch):
    assert outcome("run", "actions", "--task", TASK, "--root", tiny.root, "--workers", "0", *SMALL) == 0
    files = (tiny.actions_dir / "trials.parquet", tiny.actions_dir / "summary.json", tiny.actions_plot)
    one = [path.read_bytes() for path in files]
    assert outcome("run", "actions", "--task", TASK, "--root", tiny.root, "--workers", "2", *SMALL,
                   "--set", "actions.shard_trials=7") == 0
    two = [path.read_bytes() for path in files]
    assert one == two

    trials = read_parquet(tiny.actions_dir / "trials.parquet", ACTION_TRIALS_V1).to_pylist()
    summary = read_summary(tiny.actions_dir / "summary.json")
    keys = [m["key"] for m in json.loads((tiny.modes_dir / "modes.json").read_text())["modes"]]
    assert [m["key"] for m in summary["modes"]] == keys and len(keys) >= 2
    candidates = summary["candidates"]
    assert len(trials) == sum(m["placements"] for m in summary["modes"]) * len(candidates) * 2
    for mode in summary["modes"]:
        assert 1 <= mode["placements"] <= 3
        for figures in mode["primitives"]:
            rows = [t for t in trials if t["mode"] == mode["key"] and t["primitive"] == figures["primitive"]]
            judged = [t for t in rows if t["status"] == "ok"]
            assert figures["trials"] == len(rows) and figures["judged"] == len(judged)
            assert figures["successes"] == sum(t["success"] for t in judged)
            low, high = figures["ci95"]
            assert low <= figures["p_success"] <= high
            assert all(t["new_mode"] in (*keys, "success") for t in judged)
            assert all((t["new_mode"] == "success") == t["success"] for t in judged)
            assert all(math.isfinite(v) for t in rows for v in json.loads(t["sampled"]).values())
        assert mode["recommended"] in candidates
    plotted = tiny.actions_plot.read_text().splitlines()
    assert plotted[0].startswith("mode_primitive,p_success,ci95_low,ci95_high")
    assert len(plotted) - 1 == sum(1 for m in summary["modes"] for f in m["primitives"] if f["judged"])
    units = {f.name: f.metadata[b"unit"].decode() for f in pq.read_schema(tiny.actions_dir / "trials.parquet")}
    assert units["cost_s"] == "s"

    # the labeller's table shows each mode's measured best beside its label
    monkeypatch.setenv("COLUMNS", "250")
    capsys.readouterr()
    assert outcome("modes", TASK, "--root", tiny.root) == 0
    out = capsys.readouterr().out
    assert "measured best" in out
    for mode in summary["modes"]:
        best = next(f for f in mode["primitives"] if f["primitive"] == mode["best"])
        line = next(line for line in out.splitlines() if f" {mode['key']} " in line)
        assert f"{best['primitive']} {best['p_success']:.0%}" in line, line


def test_the_modes_table_has_no_measured_column_before_the_stage_ran(tiny, outcome, capsys, tmp_path, monkeypatch):
    root = tmp_path
    shutil.copytree(tiny.modes_dir, TaskPaths(root, TASK).modes_dir)
    monkeypatch.setenv("COLUMNS", "250")
    assert outcome("modes", TASK, "--root", root) == 0
    assert "measured best" not in capsys.readouterr().out


@pytest.mark.parametrize(("key", "value"), [("actions.trials", 0), ("actions.episodes_per_mode", -1),
                                            ("actions.primitives.push_towards_centre.speed_m_s", 0),
                                            ("actions.candidates.cuboid_placement", "[no_action, shove]")])
def test_bad_params_fail_before_any_work_naming_the_key(tmp_path, outcome, capsys, key, value):
    write_params(tmp_path)
    assert outcome("run", "actions", "--task", TASK, "--root", tmp_path, "--set", f"{key}={value}") == 2
    assert key in capsys.readouterr().err.replace("\n", "")
    assert not TaskPaths(tmp_path, TASK).actions_dir.exists()


def test_a_draw_stays_put_as_the_dataset_grows():
    rows = [{"episode": e, "object": o, "mode": "m"} for e in range(40) for o in range(3)]
    small = draw(rows, ["m"], 10, 0, TASK)["m"]
    grown = draw(rows + [{"episode": e, "object": 0, "mode": "m"} for e in range(40, 80)], ["m"], 10, 0, TASK)["m"]
    assert len(small) == len(grown) == 10
    kept = [r for r in grown if r["episode"] < 40]
    assert all(r in small for r in kept)  # an old placement drawn now was drawn before
    assert draw(rows, ["m"], 10, 1, TASK)["m"] != small  # another seed, another draw


def test_wilson_and_the_recommendation():
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson(0, 10)[0] == 0.0 and wilson(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)
    assert wilson(0, 0) == (0.0, 1.0)

    def figures(name, p, low, cost):
        return {"primitive": name, "judged": 100, "p_success": p, "ci95": [low, min(1.0, low + 0.2)], "mean_cost_s": cost}

    options = [figures("cheap", 0.70, 0.60, 1.0), figures("best", 0.75, 0.64, 9.0), figures("poor", 0.2, 0.12, 0.0)]
    assert recommend(options, 0.05) == ("best", "cheap")
    assert recommend(options, 0.01) == ("best", "best")
    assert recommend([{**options[0], "judged": 0}], 0.05) == (None, None)
