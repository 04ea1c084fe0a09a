"""Adding a task is one package and one params block: a toy task (tests/toy_task.py) copied into
a project copy is registered, gets its stages in the generated dvc.yaml, and runs through
every stage of the placement pipeline, from simulation to a scored model."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import yaml

from tests.conftest import REPO, write_params
from tests.test_dvc_pipeline import _copy_project

TOY = "rim_drop"
STAGES = ("simulate", "features", "modes", "labels", "render", "preprocess", "render_robust", "preprocess_robust",
          "train", "evaluate")
# One process for every stage (each 'outcome run' in a process of its own would import the
# stack ten times); the same commands dvc.yaml runs.
SCRIPT = """
import sys
from cli.main import main
for command in sys.argv[1:]:
    if main(command.split()) != 0:
        sys.exit(f"failed: outcome {command}")
"""


@pytest.mark.slow
@pytest.mark.sim
def test_a_task_is_one_package_and_one_params_block(tmp_path):
    root = tmp_path / "project"
    _copy_project(root)
    package = root / "stages" / "tasks" / TOY
    package.mkdir()
    (package / "__init__.py").write_text((REPO / "tests" / "toy_task.py").read_text())
    write_params(root)
    params = yaml.safe_load((root / "params.yaml").read_text())
    params["tasks"][TOY] = {  # the one params block, with the pipeline blocks dvc.yaml tracks
        "episodes": 120, "render": {"viewpoint": {}, "plane_removal": True}, "preprocess": {"channels": None, "bitmap": {}},
        "train": {"model": "cnn_small", "model_kwargs": {}, "channels": None, "epochs": None, "aux_features": []},
    }
    params["modes"]["min_samples"] = [5, 10]
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    env = {**os.environ, "PYTHONPATH": str(root)}
    commands = ["dvc-yaml --write", "list", *(f"run {s} --task {TOY} --workers 0" for s in STAGES)]
    result = subprocess.run([sys.executable, "-c", SCRIPT, *commands], cwd=root, env=env, capture_output=True,
                            text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert TOY in result.stdout  # outcome list names it

    pipeline = yaml.safe_load((root / "dvc.yaml").read_text())
    assert TOY in pipeline["vars"][0]["placement_tasks"]
    metrics = json.loads((root / "models" / TOY / "metrics.json").read_text())
    assert metrics["task"] == TOY and metrics["model"] == "cnn_small" and 0.0 <= metrics["validation"]["top1_accuracy"] <= 1.0
    assert metrics["robust"]["images"] >= 1
    catalogue = json.loads((root / "datasets" / TOY / "modes" / "modes.json").read_text())
    assert catalogue["task"] == TOY and catalogue["modes"]  # the failures form at least one mode
    assert (root / "datasets" / TOY / "depth").is_dir() and not (REPO / "stages" / "tasks" / TOY).exists()

