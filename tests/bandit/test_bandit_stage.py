"""Stage ``bandit`` end to end on a small run: tables, plot data, figures, summary."""

from __future__ import annotations

import csv
from pathlib import Path
from types import SimpleNamespace

import pyarrow.parquet as pq
import pytest

from pipeline.artefacts import read_parquet, read_provenance
from pipeline.params import params_hash
from pipeline.stage import StageContext
from schemas.bandit import EXCAVATION_SUMMARY_V1, EXCAVATION_TRACE_V1, MOBILITY_SUMMARY_V1, MOBILITY_TRACE_V1
from stages.bandit import stage
from stages.bandit.params import BanditParams, MobilityParams
from stages.catalogue import STAGES


def _small() -> BanditParams:
    mobility = MobilityParams(steps=60, change_step=20, drift_end_step=40, slope_window=10)
    return BanditParams(seed=3, runs=12, mobility=mobility)


@pytest.fixture(scope="module")
def produced(tmp_path_factory) -> tuple[Path, dict]:
    """One small stage run shared by the tests that only read its outputs."""
    root = tmp_path_factory.mktemp("bandit")
    return root, stage.run(StageContext("bandit", SimpleNamespace(bandit=_small()), root))


def test_stage_writes_every_artefact(produced) -> None:
    root, summary = produced
    params = _small()
    out = root / "datasets" / "bandit"
    assert STAGES.get("bandit").needs_task is False and STAGES.get("bandit").section == ("bandit", BanditParams)
    mobility = read_parquet(out / "mobility_trace.parquet", MOBILITY_TRACE_V1)
    assert mobility.num_rows == 6 * 4 * 60
    rows = read_parquet(out / "mobility_summary.parquet", MOBILITY_SUMMARY_V1).to_pylist()
    assert len(rows) == 24 and {r["runs"] for r in rows} == {12}
    trace = read_parquet(out / "excavation_trace.parquet", EXCAVATION_TRACE_V1)
    assert trace.num_rows == 4 * 12 * 8 and len(trace.column("action_values")[0].as_py()) == 3
    x_rows = read_parquet(out / "excavation_summary.parquet", EXCAVATION_SUMMARY_V1).to_pylist()
    assert {r["policy"]: r["sequence"] for r in x_rows}["piu_ed"] == "raking,sweeping,chomping,raking"
    found = read_provenance(out / "mobility_summary.parquet")
    assert (found.stage, found.params_hash) == ("bandit", params_hash(params))
    schema = pq.read_schema(out / "mobility_trace.parquet")
    assert schema.field("disappointment_mean").metadata[b"unit"] == b"kJ/m"
    assert pq.read_schema(out / "excavation_trace.parquet").field("cost").metadata[b"unit"] == b"kJ/cm^3"
    with open(out / "plots" / "mobility.csv") as handle:
        reader = csv.reader(handle)
        assert next(reader) == ["step", "policy", "scenario", "mean", "lo", "hi"]
        assert sum(1 for _ in reader) == 6 * 4 * 60
    with open(out / "plots" / "mobility_step_to_optimal.csv") as handle:
        assert next(csv.reader(handle)) == ["step", "epsilon_greedy", "ucb1", "piu", "piu_ed"]
    assert (out / "plots" / "excavation.csv").exists()
    for png in ("mobility.png", "excavation.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert summary["excavation PIU"].startswith("raking, sweeping, chomping, chomping")
    assert summary["written to"] == "datasets/bandit"
    assert not list(out.parent.glob(".bandit.partial-*"))


def test_stage_is_deterministic(tmp_path: Path) -> None:
    mobility = MobilityParams(steps=30, change_step=10, drift_end_step=20, slope_window=5,
                              scenarios=("step_to_optimal",))
    params = BanditParams(seed=3, runs=12, mobility=mobility)
    tables = []
    for name in ("a", "b"):
        stage.run(StageContext("bandit", SimpleNamespace(bandit=params), tmp_path / name))
        tables.append(pq.read_table(tmp_path / name / "datasets" / "bandit" / "mobility_summary.parquet"))
    assert tables[0].equals(tables[1])


def test_excavation_trace_marks_missing_rates_as_null(produced) -> None:
    trace = pq.read_table(produced[0] / "datasets" / "bandit" / "excavation_trace.parquet").to_pylist()
    ucb = [r for r in trace if r["policy"] == "ucb1" and r["run"] == 0]
    ed = [r for r in trace if r["policy"] == "piu_ed" and r["run"] == 0]
    assert all(r["update_rate"] is None for r in ucb)
    assert [round(r["update_rate"], 4) for r in ed[:4]] == [0.1, 0.1, 0.1061, 0.1]
    assert [r["crust_intact"] for r in ed[:4]] == [True, True, True, False]
    assert [r["action"] for r in ed[:4]] == ["raking", "sweeping", "chomping", "raking"]
