"""The robustness suite (``render_shifts``, ``preprocess_shifts``, ``evaluate``'s families), the
training render's randomisation and ``outcome predict`` on real-frame-like input.

One small clutter project: simulated, rendered with the default randomisation, preprocessed,
its validation episodes measured through every family, a model trained one epoch and
scored. The assertions are about what each family changes, not about accuracy.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from cli.main import main
from pipeline.stage import StageContext
from schemas.depth import FLAG_OK
from stages.catalogue import load_project_params
from stages.imaging.render import episode_measurement, render_into
from stages.imaging.suite import suite_families, unrandomised, validation_episodes
from stages.tasks import TASKS
from tests.conftest import REPO, write_params

pytestmark = pytest.mark.sim
TASK = "clutter_placement"
EPISODES = 12
FAMILIES = ["clean", "calibration", "khoshelham_elberink", "fankhauser_tof", "camera_motion", "arm_in_view",
            "container_pose", "intrinsics"]


def run(root: Path, stage: str, *args: str) -> int:
    return main(["run", stage, "--task", TASK, "--root", str(root), "--workers", "0", *args])


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("suite")
    write_params(root)
    shutil.copytree(REPO / "labels", root / "labels")
    assert run(root, "simulate", "--set", f"tasks.{TASK}.episodes={EPISODES}") == 0
    for stage in ("features", "render", "preprocess", "render_shifts", "preprocess_shifts"):
        assert run(root, stage) == 0, stage
    assert run(root, "train", "--set", "train.epochs=1") == 0
    assert run(root, "evaluate") == 0
    return root


def frames(root: Path, family: str, folder: str = "suite/depth") -> list[dict]:
    files = sorted((root / "datasets" / TASK / folder / family).glob("frames-*.parquet"))
    return [row for f in files for row in pq.read_table(f).to_pylist()]


def depth(row: dict, column: str = "depth_mm") -> np.ndarray:
    return np.frombuffer(row[column], "<u2").reshape(row["height"], row["width"]).astype(np.float64) / 1000


def context(root: Path) -> StageContext:
    return StageContext("render", load_project_params(root / "params.yaml"), root, TASK)


def test_clean_family_is_what_render_makes_without_randomisation(project, tmp_path):
    ctx = context(project)
    clean = frames(project, "clean")
    assert [r["episode"] for r in clean] == sorted(validation_episodes(ctx))
    render_into(ctx, unrandomised(ctx.params.render), tmp_path / "depth", keep_episodes=validation_episodes(ctx))
    again = [row for f in sorted((tmp_path / "depth").glob("frames-*.parquet")) for row in pq.read_table(f).to_pylist()]
    for mine, theirs in zip(clean, again, strict=True):
        assert (mine["depth_mm"], mine["before_depth_mm"], mine["mask"]) == \
               (theirs["depth_mm"], theirs["before_depth_mm"], theirs["mask"])
    trained = {r["episode"]: r for r in frames(project, "", folder="depth")}
    assert any(trained[r["episode"]]["depth_mm"] != r["depth_mm"] for r in clean)  # the training frames: randomised


def test_each_render_family_changes_what_it_names_and_nothing_else(project):
    clean = frames(project, "clean")
    for row, calibrated in zip(clean, frames(project, "calibration"), strict=True):
        a, b = depth(row), depth(calibrated)
        both = (a > 0) & (b > 0)
        scale, offset = np.polyfit(a[both], b[both], 1)
        assert abs(scale - 1) <= 0.0201 and abs(offset) <= 0.0051 + 0.001 and calibrated["mask"] == row["mask"]
        assert not np.allclose(a[both], b[both], atol=0.0015)
    for family in ("camera_motion", "arm_in_view"):  # the frame before only
        moved = frames(project, family)
        assert all(m["depth_mm"] == r["depth_mm"] for m, r in zip(moved, clean, strict=True))
        assert all(m["before_depth_mm"] != r["before_depth_mm"] for m, r in zip(moved, clean, strict=True))
    nearer = [np.mean(depth(m, "before_depth_mm") > 0) < np.mean(depth(r, "before_depth_mm") > 0)
              for m, r in zip(frames(project, "arm_in_view"), clean, strict=True)]
    assert sum(nearer) >= len(clean) - 1  # the arm hides (or is too near to measure) part of most frames before
    for family in ("khoshelham_elberink", "fankhauser_tof"):
        other = frames(project, family)
        assert all(o["mask"] == r["mask"] and o["depth_mm"] != r["depth_mm"] for o, r in zip(other, clean, strict=True))
        errors = [np.median(np.abs(depth(o) - depth(r))[(depth(o) > 0) & (depth(r) > 0)]) for o, r in zip(other, clean)]
        assert max(errors) < 0.01  # another sensor's noise, about the same scene


def test_preprocessing_families_believe_another_container_and_camera(project):
    root = project / "datasets" / TASK / "suite" / "preprocessed"
    assert sorted(p.name for p in root.iterdir()) == sorted(["MANIFEST.json", *FAMILIES])

    def shard(family: str) -> list[dict]:
        return pq.read_table(root / family / "shard-00000.parquet").to_pylist()

    clean = shard("clean")
    for family in ("container_pose", "intrinsics"):
        believed = shard(family)
        assert [b["episode"] for b in believed] == [c["episode"] for c in clean]
        assert all(b["input"] != c["input"] for b, c in zip(believed, clean))
        assert any((b["crop_u_px"], b["crop_v_px"]) != (c["crop_u_px"], c["crop_v_px"]) for b, c in zip(believed, clean))
    listed = pq.read_table(root / "calibration" / "frames.parquet").to_pylist()
    assert [r["episode"] for r in listed] == [r["episode"] for r in frames(project, "calibration")]


def test_evaluate_scores_every_family_and_counts_flagged_frames(project, capsys):
    model_dir = project / "models" / TASK
    metrics = json.loads((model_dir / "metrics.json").read_text())
    assert list(metrics["shifts"]) == FAMILIES
    for scores in metrics["shifts"].values():
        assert scores["images"] + scores["flagged"] == scores["frames"] == metrics["shifts"]["clean"]["frames"]
        assert 0.0 <= scores["top1_accuracy"] <= 1.0 and set(scores["recall"]) <= {"success", "failure"}
    assert (model_dir / "shifts.csv").read_text().splitlines()[0] == "family,score,images,flagged"
    assert "| intrinsics |" in (model_dir / "MODEL_CARD.md").read_text()
    # A sensor that sees nothing beyond 0.6 m flags every frame: scored, as misjudged, not dropped.
    blind = "evaluate.shifts.blind={kind: noise, recipe: fankhauser_tof, fankhauser_tof: {max_range_m: 0.6}}"
    for stage in ("render_shifts", "preprocess_shifts", "evaluate"):
        assert run(project, stage, "--set", blind) == 0, stage
    shifted = json.loads((model_dir / "metrics.json").read_text())["shifts"]
    assert shifted["blind"]["flagged"] == shifted["blind"]["frames"] > 0
    assert shifted["blind"]["images"] == 0 and shifted["blind"]["top1_accuracy"] == 0.0
    capsys.readouterr()
    assert main(["scores", "--root", str(project), "--task", TASK, "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert set(table[TASK]) == {"validation", *FAMILIES, "blind"} and table[TASK]["blind"] == 0.0
    assert main(["scores", "--root", str(project)]) == 0  # a table per task, a row per family
    text = capsys.readouterr().out
    assert text.lstrip().startswith(TASK) and all(f in text for f in FAMILIES) and "0.000 [" in text
    assert main(["scores", "--root", str(project), "--task", "stacking"]) == 2


def test_families_that_change_the_frame_before_apply_only_to_tasks_with_one(project):
    shifts = load_project_params(project / "params.yaml").evaluate.shifts
    assert list(suite_families(shifts, TASKS.get(TASK))) == FAMILIES
    assert list(suite_families(shifts, TASKS.get("cuboid_placement_single"))) == \
        ["clean", "calibration", "khoshelham_elberink", "fankhauser_tof", "container_pose", "intrinsics"]


def test_randomisation_draws_one_sensor_per_episode_from_its_own_stream(project):
    params = load_project_params(project / "params.yaml").render
    first = episode_measurement(TASK, 3, params, 0)
    assert repr(first) == repr(episode_measurement(TASK, 3, params, 0))
    other = episode_measurement(TASK, 4, params, 0)
    assert first.kinect != other.kinect and first.after_calibration != other.after_calibration
    ranges = params.randomise
    for index in range(50):
        m = episode_measurement(TASK, index, params, 0)
        assert ranges.lateral_sigma_px[0] <= m.kinect.lateral_sigma_px <= ranges.lateral_sigma_px[1]
        assert abs(m.after_calibration[0] - 1) <= ranges.calibration_scale_share
        assert np.abs(m.before_translation_m).max() <= ranges.camera_motion_translation_m
    off = unrandomised(params)
    assert episode_measurement(TASK, 3, off, 0).kinect == params.kinect


def test_predict_takes_an_h_w_1_array_checks_its_size_and_names_unlabelled_modes(project, tmp_path, capsys):
    row = next(r for r in frames(project, "clean") if r["flag"] == FLAG_OK)
    after, before = tmp_path / "after.npy", tmp_path / "before.npy"
    np.save(after, np.where(depth(row) > 0, depth(row), np.nan).astype(np.float32)[..., None])
    before_m = depth(row, "before_depth_mm")
    np.save(before, np.where(before_m > 0, before_m, np.nan).astype(np.float32))
    model = project / "models" / TASK / "model.pt"
    container = tmp_path / "container.json"
    container.write_text(json.dumps({"pose_in_camera": np.eye(4).tolist(), "inner_size_m": [0.4, 0.3, 0.2]}))
    args = ["predict", str(model), str(after), "--before", str(before), "--container", str(container), "--json"]
    capsys.readouterr()
    assert main([*args, "--root", str(tmp_path)]) == 0  # labels from the model's project, not --root
    out = capsys.readouterr()
    result = json.loads(out.out.strip().splitlines()[-1])
    assert result["labels"] == str(project / "labels" / f"{TASK}.yaml")
    assert result["unlabelled"] == ["failure"] and result["action"] in (None, "no action")  # no modes stage here
    labels = tmp_path / "labels.yaml"
    labels.write_text("success: leave it\n")
    assert main([*args, "--labels", str(labels)]) == 0
    out = capsys.readouterr()
    assert "1 mode(s) without a corrective action" in out.err and "failure" in out.err
    assert json.loads(out.out.strip().splitlines()[-1])["unlabelled"] == ["failure"]
    small = tmp_path / "small.npy"
    np.save(small, np.full((100, 120, 1), 1.0, np.float32))
    assert main(["predict", str(model), str(small), "--labels", str(labels)]) == 2
    assert "the image is 120x100 px; this model reads 128x128 px crops" in capsys.readouterr().err
    np.save(small, np.full((100, 120, 2), 1.0, np.float32))
    assert main(["predict", str(model), str(small), "--labels", str(labels)]) == 2
    assert "expected an H x W (or H x W x 1) float array" in capsys.readouterr().err
