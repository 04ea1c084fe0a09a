"""The repro benchmark's log reading: stage times, their sums per kind and task, the scores."""

from __future__ import annotations

import importlib.util
import json
import sys

import pytest

from tests.conftest import REPO


def load_benchmark():
    """benchmarks/repro_speed.py as a module (the benchmarks are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location("repro_speed", REPO / "benchmarks" / "repro_speed.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("repro_speed", module)
    spec.loader.exec_module(module)
    return module


LOG = """\
START 2026-12-18T06:11:20+00:00
0 bash scripts/install-system-deps.sh
88 PATH="/x/.venv/bin:$PATH" .venv/bin/dvc repro
92 Running stage 'simulate@cuboid_placement':
92 > outcome run simulate --task cuboid_placement
226 Updating lock file 'dvc.lock'
228 Running stage 'simulate@cuboid_placement_single':
280 Running stage 'bandit':
300 Running stage 'train_variant@stacking_resnet':
400 Running stage 'evaluate_ensemble@stacking_ensemble':
410 Running stage 'render_robust@stacking':
450 Results:
451   datasets/<task>/episodes/ ...
"""


def test_stage_times_run_from_one_stage_line_to_the_next_and_end_at_the_results():
    bench = load_benchmark()
    rows, end = bench.stage_times(LOG.splitlines())
    assert end == 450
    assert [(r["stage"], r["item"], r["seconds"]) for r in rows] == [
        ("simulate", "cuboid_placement", 136), ("simulate", "cuboid_placement_single", 52),
        ("bandit", None, 20), ("train_variant", "stacking_resnet", 100),
        ("evaluate_ensemble", "stacking_ensemble", 10), ("render_robust", "stacking", 40)]
    by_kind, by_task, table = bench.summarise(rows, bench.item_tasks(REPO / "params.yaml"))
    assert by_kind == {"simulate": 188, "bandit": 20, "train": 100, "evaluate": 10, "render": 40}
    # Variants and ensembles count for their task (params.yaml), the single-cuboid task for itself.
    assert by_task == {"cuboid_placement": 136, "cuboid_placement_single": 52, "no task": 20, "stacking": 150}
    assert sum(by_kind.values()) == sum(by_task.values()) == 450 - 92
    assert table["simulate"] == {"cuboid_placement": 136, "cuboid_placement_single": 52}
    assert table["train"] == {"stacking": 100} and table["bandit"] == {"no task": 20}


def test_the_benchmark_reads_a_kept_log_and_the_models_metrics(tmp_path, capsys, monkeypatch):
    bench = load_benchmark()
    log = tmp_path / "repro.log"
    log.write_text(LOG)
    model = tmp_path / "models" / "stacking" / "variants" / "stacking_resnet"
    model.mkdir(parents=True)
    (model / "metrics.json").write_text(json.dumps({
        "kind": "classifier", "model": "resnet_slim", "validation": {"top1_accuracy": 0.96198},
        "robust": {"top1_accuracy": 0.97338}, "train_images_per_s": 290.0,
        "inference_ms_per_image_1_core": 5.1}))
    (tmp_path / "params.yaml").write_text((REPO / "params.yaml").read_text())
    monkeypatch.setattr(sys, "argv", ["repro_speed.py", "--log", str(log), "--root", str(tmp_path)])
    with pytest.raises(SystemExit) as stop:
        bench.main()
    assert stop.value.code == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert figures["complete"] and figures["total_s"] == 450 and figures["before_first_stage_s"] == 92
    assert figures["models"] == {"stacking/variants/stacking_resnet": {
        "model": "resnet_slim", "score": "top1_accuracy", "validation": 0.962, "second_test_set": 0.9734,
        "train_images_per_s": 290.0, "inference_ms_1_core": 5.1}}


def test_a_failed_run_is_reported_with_its_status(tmp_path, capsys, monkeypatch):
    bench = load_benchmark()
    log = tmp_path / "repro.log"
    log.write_text("0 make repro\n5 Running stage 'simulate@stacking':\n9 FAILED\n")
    monkeypatch.setattr(sys, "argv", ["repro_speed.py", "--log", str(log)])
    with pytest.raises(SystemExit) as stop:
        bench.main()
    assert stop.value.code == 1
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-2].startswith("FAILED") and json.loads(out[-1])["complete"] is False


def test_a_command_is_logged_line_by_line_with_its_seconds_and_its_outcome(tmp_path, capsys):
    bench = load_benchmark()
    ok, failed = tmp_path / "ok.log", tmp_path / "failed.log"
    assert bench.timestamped_run([sys.executable, "-c", "print(\"Running stage 'bandit':\")"], tmp_path, ok) == 0
    assert bench.timestamped_run([sys.executable, "-c", "raise SystemExit(3)"], tmp_path, failed) == 3
    assert ok.read_text().splitlines() == ["0 Running stage 'bandit':", "0 Results:"]
    assert failed.read_text().splitlines() == ["0 FAILED"]
