"""A real `dvc repro` on a tiny parameter set in a temporary copy of the project, and the
agreement of dvc.yaml with the paths the stages write."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from cli.dvc_yaml import generate
from pipeline.paths import TaskPaths
from tests.conftest import REPO, write_params
from tests.test_repro_speed import load_benchmark

COPIED = ("cli", "pipeline", "stages", "schemas", "labels", "assets", "dvc.yaml", ".dvcignore", ".dvc/config")


def _dvc(cwd: Path, *args: str, **env: str) -> subprocess.CompletedProcess:
    bin_dir = Path(sys.executable).parent
    # A guard against a hung stage, not a speed limit: the tiny pipeline has some 50 stages,
    # each a process importing torch, and took 330 s to over 600 s on slow two-core hosts.
    # In-process shards: a dask cluster per stage would cost more than these tiny stages
    # (the runner's own tests use real clusters).
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}", "DVC_NO_ANALYTICS": "1",
           "OUTCOME_WORKERS": "0", **env}
    return subprocess.run([str(bin_dir / "dvc"), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=1800)


def _copy_project(dest: Path) -> None:
    for name in COPIED:
        source = REPO / name
        if source.is_dir():
            shutil.copytree(source, dest / name, ignore=shutil.ignore_patterns("__pycache__"))
        elif source.exists():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)


@pytest.mark.slow
@pytest.mark.sim
def test_dvc_repro_builds_the_pipeline_from_params(tmp_path):
    _copy_project(tmp_path)
    write_params(tmp_path)
    # 24 episodes are too few for the shipped labels' modes to appear: warn on orphans.
    params = yaml.safe_load((tmp_path / "params.yaml").read_text())
    params["labels"]["orphans"] = "warn"
    params["modes"]["min_samples"] = [5, 10]
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    imports = tmp_path / "imports.jsonl"
    result = _dvc(tmp_path, "repro", OUTCOME_IMPORTS_LOG=str(imports))
    assert result.returncode == 0, result.stdout + result.stderr
    _assert_imports_are_deps(imports)
    paths = TaskPaths(tmp_path, "cuboid_placement")
    assert pq.read_table(paths.episodes_table).num_rows == 24
    assert pq.read_table(paths.features).num_rows == pq.read_table(paths.objects_table).num_rows
    assert (paths.modes_dir / "modes.json").exists() and (paths.modes_dir / "actions.json").exists()
    assert (tmp_path / "datasets" / "bandit" / "mobility.png").exists()
    for variant in params["train"]["variants"]:  # every model variant trained and scored beside its task's model
        task = params["train"]["variants"][variant]["task"]
        assert (TaskPaths(tmp_path, task).variant_dir(variant) / "metrics.json").exists(), variant
    for name, ensemble in params["train"]["ensembles"].items():  # and every ensemble of them
        assert (TaskPaths(tmp_path, ensemble["task"]).ensemble_dir(name) / "metrics.json").exists(), name
    # The repro benchmark reads DVC's own output: one row per stage run, every dvc.yaml stage.
    bench = load_benchmark()
    rows, _ = bench.stage_times([f"0 {line}" for line in result.stdout.splitlines()])
    assert len(rows) == result.stdout.count("Running stage '")
    assert {row["stage"] for row in rows} == set(yaml.safe_load((tmp_path / "dvc.yaml").read_text())["stages"])
    scores = bench.model_scores(tmp_path)
    assert len(scores) == len(list((tmp_path / "models").glob("**/metrics.json"))) >= 4
    assert all(0.0 <= entry["validation"] <= 1.0 for entry in scores.values())
    # Every byte of every artefact reads back: manifests, page and chunk checksums, provenance chain.
    verified = subprocess.run([str(Path(sys.executable).parent / "outcome"), "verify", "--all"], cwd=tmp_path,
                              capture_output=True, text=True)
    assert verified.returncode == 0, verified.stdout + verified.stderr
    assert "no problems" in verified.stderr
    again = _dvc(tmp_path, "repro")
    assert again.returncode == 0 and "didn't change" in again.stdout
    # Only train.* changed (its split aside, which picks the validation episodes that enrich and the
    # robust test sets draw): no stage that simulates, renders or preprocesses would rerun.
    kept = (tmp_path / "params.yaml").read_text()
    params = yaml.safe_load(kept)
    params["train"].update(learning_rate=0.001, epochs=3, seed=1, batch_size=32, patience=2)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    dry = _dvc(tmp_path, "repro", "--dry")
    rerun = {line.split("'")[1].split("@")[0] for line in dry.stdout.splitlines() if line.startswith("Running stage '")}
    assert dry.returncode == 0 and "train" in rerun, dry.stdout + dry.stderr
    assert not {s for s in rerun if s.startswith(("simulate", "enrich", "render", "preprocess"))}, rerun
    (tmp_path / "params.yaml").write_text(kept)
    # A parameter change re-runs exactly the stages that depend on it.
    params = yaml.safe_load((tmp_path / "params.yaml").read_text())
    params["features"]["bounds_tolerance_m"] = 0.004
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    status = _dvc(tmp_path, "status")
    assert "features@cuboid_placement" in status.stdout and "simulate@cuboid_placement" not in status.stdout


def _assert_imports_are_deps(log: Path) -> None:
    """Every project file a stage imported while it ran lies among its dvc.yaml deps (a file,
    or a folder holding it): an import that the generator's reading of the source missed
    would show here. (What the CLI loads before the stage, the catalogue and every params
    section and task, is the static closure's to cover: tests/test_layout.py.)"""
    instances = {stage["cmd"]: stage for _, _, stage in _stage_instances()}
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(records) >= len(instances)  # every stage ran and logged
    for record in records:
        cmd = f"outcome run {record['stage']}" + (f" --task {record['task']}" if record["task"] else "") + (
            f" --variant {record['variant']}" if record["variant"] else "")
        deps = [Path(d) for d in instances[cmd].get("deps", [])]
        for name in record["files"]:
            file = Path(name).relative_to(REPO)
            assert any(file == d or d in file.parents for d in deps), f"{cmd} imported {file}, not among its deps"


def _lookup(tree: dict, dotted: str):
    for part in dotted.split("."):
        tree = tree[part]
    return tree


def _stage_instances() -> list[tuple[str, str | None, dict]]:
    """(stage name, task or None, stage body with ${item}, ${key} and ${item.task} filled in) of
    dvc.yaml; a foreach over a dict (the model variants) is resolved from params.yaml, as dvc does."""
    pipeline = yaml.safe_load((REPO / "dvc.yaml").read_text())
    variables = {k: v for entry in pipeline.get("vars", []) for k, v in entry.items()}
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    instances = []
    for name, stage in pipeline["stages"].items():
        if "foreach" not in stage:
            instances.append((name, None, stage))
            continue
        items = stage["foreach"]
        if isinstance(items, str):  # ${var}: dvc.yaml's vars first, then params.yaml
            key = items.strip("${}")
            items = variables[key] if key in variables else _lookup(params, key)
        text = yaml.safe_dump(stage["do"])
        if isinstance(items, dict):
            for key, item in items.items():
                body = yaml.safe_load(text.replace("${key}", key).replace("${item.task}", item["task"]))
                instances.append((name, item["task"], body))
        else:
            for item in items:
                instances.append((name, item, yaml.safe_load(text.replace("${item}", str(item)))))
    return instances


def test_dvc_yaml_is_what_the_catalogue_generates():
    """dvc.yaml is made by 'outcome dvc-yaml --write' from the stage declarations; a stale one fails here."""
    assert (REPO / "dvc.yaml").read_text() == generate(REPO), "dvc.yaml is stale: run 'outcome dvc-yaml --write'"


def test_dvc_yaml_outs_are_the_stage_paths():
    checked = 0
    for name, task, stage in _stage_instances():
        if task is None:
            continue
        paths = TaskPaths(REPO, task)
        expected = {
            "simulate": [paths.episodes_dir],
            "simulate_piles": [paths.episodes_dir],
            "features": [paths.features],
            "modes": [paths.modes_dir / "modes.parquet", paths.modes_dir / "modes.json"],
            "labels": [paths.modes_dir / "actions.json"],
            "render": [paths.depth_dir],
            "preprocess": [paths.preprocessed_dir],
            "stiction": [paths.stiction_table],
        }.get(name)
        if name == "train_variant":
            expected = [paths.variant_dir(_variants_of(stage)[0]) / "model.pt"]
        if name == "ensemble":
            expected = [paths.ensemble_dir(_variants_of(stage)[0]) / "model.pt"]
        if expected is None:
            continue
        outs = [REPO / str(next(iter(o)) if isinstance(o, dict) else o) for o in stage["outs"]]
        assert outs == expected, name
        if name in ("train_variant", "ensemble"):
            assert stage["cmd"] == f"outcome run {name.removesuffix('_variant')} --task {task} --variant {_variants_of(stage)[0]}"
        else:
            assert stage["cmd"] == f"outcome run {name.removesuffix('_piles')} --task {task}"
        checked += 1
    assert checked >= 4 * 6 + 2  # six stages for each placement task at least, and two model variants


def test_a_stage_depends_on_the_code_it_imports_and_on_no_other():
    """The modes stage's deps cover schemas/features.py (where the keys' words live) and its own
    modules, and not the render stage's."""
    modes = yaml.safe_load(generate(REPO))["stages"]["modes"]["do"]["deps"]
    deps = [Path(d) for d in modes]
    for module in ("schemas/features.py", "stages/modes/discovery.py", "stages/modes/clustering.py", "stages/modes/keys.py"):
        assert any(Path(module) == d or d in Path(module).parents for d in deps), module
    assert not any(str(d).startswith(("stages/imaging", "stages/learning", "stages/depth/raycast")) for d in deps)


def _variants_of(stage: dict) -> list[str]:
    """The variant name in a resolved train_variant stage's command."""
    return [stage["cmd"].split("--variant ")[1]]


def test_every_parameter_dvc_tracks_is_in_the_default_params():
    """``dvc repro`` stops at a stage whose tracked parameter key is missing from params.yaml."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    for name, task, stage in _stage_instances():
        for entry in stage.get("params", []):
            keys = [entry] if isinstance(entry, str) else [k for group in entry.values() for k in group]
            for key in keys:
                node = params
                for part in key.split("."):
                    assert isinstance(node, dict) and part in node, f"stage {name}@{task}: params.yaml lacks {key!r}"
                    node = node[part]
