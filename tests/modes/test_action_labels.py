"""Labels that name a corrective-action primitive: the YAML form, the labels check against the
registry and the task's candidates, and the measured rates shown beside the labeller's choice.
Built by hand (a catalogue, a summary, a labels file): no simulation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from rich.console import Console

from cli import predict as predict_module
from cli import report
from cli.predict import measured_action, print_prediction
from pipeline.errors import InputError
from pipeline.paths import TaskPaths
from stages.actions import PRIMITIVES
from stages.modes.action_summary import write_summary
from stages.modes.catalogue import write_catalogue
from stages.modes.labels import Label, read_label_entries, read_labels
from tests.conftest import write_params

TASK = "cuboid_placement"
MODES = ("inside-above-rim", "outside-below-rim")


def _figures(name: str, successes: int, judged: int, low: float, high: float, cost: float) -> dict:
    return {"primitive": name, "trials": judged, "judged": judged, "excluded": {}, "successes": successes,
            "p_success": successes / judged, "ci95": [low, high], "mean_cost_s": cost, "new_modes": {}}


def _summary() -> dict:
    edge = [_figures("no_action", 0, 100, 0.0, 0.037, 0.0), _figures("push_towards_centre", 16, 100, 0.101, 0.244, 6.0),
            _figures("regrasp_and_place", 37, 100, 0.282, 0.469, 12.0)]
    outside = [_figures("no_action", 0, 100, 0.0, 0.037, 0.0), _figures("push_towards_centre", 1, 100, 0.002, 0.054, 6.0),
               _figures("regrasp_and_place", 66, 100, 0.563, 0.744, 12.0)]
    return {"task": TASK, "candidates": ["no_action", "push_towards_centre", "regrasp_and_place"],
            "recommend_tolerance": 0.05, "modes": [
                {"key": MODES[0], "size": 339, "placements": 20, "primitives": edge,
                 "best": "regrasp_and_place", "recommended": "regrasp_and_place"},
                {"key": MODES[1], "size": 27190, "placements": 20, "primitives": outside,
                 "best": "regrasp_and_place", "recommended": "regrasp_and_place"}]}


def make_project(root: Path) -> TaskPaths:
    """A root with params.yaml, a two-mode catalogue and labels of both forms (no summary yet)."""
    write_params(root)
    paths = TaskPaths(root, TASK)
    paths.modes_dir.mkdir(parents=True)
    write_catalogue(paths.modes_dir / "modes.json", {
        "counts": {"placements": 1000, "failures": 900, "success": 100, "noise": 10}, "noise_share_of_failures": 0.011,
        "score": "silhouette - noise_penalty * noise share", "chosen": {"eps": 0.1, "min_samples": 20, "score": 0.5},
        "modes": [{"key": key, "size": size, "share_of_failures": size / 900, "exemplars": [],
                   "sets_apart": [{"feature": "rel_xy_max", "difference_sd": sd}]}
                  for key, size, sd in ((MODES[0], 300, -1.0), (MODES[1], 590, 1.0))]})
    paths.labels.parent.mkdir(parents=True)
    paths.labels.write_text("# labels\nsuccess: no action\n# on edge\ninside-above-rim:\n  action: push it in\n"
                            "  primitive: push_towards_centre\n# outside\noutside-below-rim: regrasp and place\n")
    return paths


@pytest.fixture
def project(tmp_path) -> TaskPaths:
    return make_project(tmp_path)


def _with_summary(paths: TaskPaths) -> None:
    paths.actions_dir.mkdir(parents=True, exist_ok=True)
    write_summary(paths.actions_dir / "summary.json", _summary())


def test_both_forms_read_and_the_stage_records_the_primitives(project, outcome, capsys):
    assert read_label_entries(project.labels) == {"success": Label("no action"),
                                                  MODES[0]: Label("push it in", "push_towards_centre"),
                                                  MODES[1]: Label("regrasp and place")}
    assert read_labels(project.labels)[MODES[0]] == "push it in"
    assert outcome("run", "labels", "--task", TASK, "--root", project.root) == 0
    actions = json.loads((project.modes_dir / "actions.json").read_text())
    assert actions["actions"][MODES[0]] == "push it in" and actions["actions"][MODES[1]] == "regrasp and place"
    assert actions["primitives"] == {"success": None, MODES[0]: "push_towards_centre", MODES[1]: None}


def test_an_old_style_labels_file_stays_valid(project, outcome, repo):
    project.labels.write_text((repo / "labels" / f"{TASK}.yaml").read_text())
    assert outcome("run", "labels", "--task", TASK, "--root", project.root) == 0
    actions = json.loads((project.modes_dir / "actions.json").read_text())
    assert set(actions["primitives"].values()) == {None} and actions["actions"][MODES[1]] == "regrasp and place"


def test_the_labels_stage_rejects_an_unknown_primitive(project, outcome, capsys):
    project.labels.write_text(f"{MODES[0]}:\n  action: shove it\n  primitive: shove\n")
    assert outcome("run", "labels", "--task", TASK, "--root", project.root) == 2
    err = capsys.readouterr().err.replace("\n", "")
    assert str(project.labels) in err and MODES[0] in err and "'shove'" in err
    assert "Known primitives: " + ", ".join(PRIMITIVES.names()) in err
    assert not (project.modes_dir / "actions.json").exists()


def test_the_labels_stage_rejects_a_primitive_the_task_does_not_try(project, outcome, capsys):
    args = ("run", "labels", "--task", TASK, "--root", project.root)
    assert outcome(*args, "--set", "actions.candidates.cuboid_placement=[no_action, regrasp_and_place]") == 2
    err = capsys.readouterr().err.replace("\n", "")
    assert MODES[0] in err and "'push_towards_centre' is not a candidate" in err
    assert "actions.candidates.cuboid_placement" in err


@pytest.mark.parametrize(("text", "message"), [
    ("m:\n  action: x\n  primitve: no_action\n", "unknown key 'primitve'"),
    ("m:\n  primitive: no_action\n", "expected a non-empty corrective action"),
    ("m:\n  action: x\n  primitive: [a]\n", "expected a primitive's name")])
def test_bad_label_mappings(tmp_path, text, message):
    (tmp_path / "l.yaml").write_text(text)
    with pytest.raises(InputError, match=message):
        read_label_entries(tmp_path / "l.yaml")


def test_label_with_a_primitive_writes_the_mapping_and_prints_its_measured_rate(project, outcome, capsys):
    _with_summary(project)
    assert outcome("label", TASK, MODES[1], "regrasp and place", "--primitive", "regrasp_and_place",
                   "--root", project.root) == 0
    out = capsys.readouterr().out
    assert read_label_entries(project.labels)[MODES[1]] == Label("regrasp and place", "regrasp_and_place")
    text = project.labels.read_text()
    assert f"{MODES[1]}:\n  action: regrasp and place\n  primitive: regrasp_and_place\n" in text
    assert "# outside\n" in text and text.index("# on edge") < text.index(MODES[0])  # comments and order kept
    assert f"measured on {MODES[1]}: regrasp_and_place 66.0% [56.3%, 74.4%] of 100 judged trials, cost 12 s" in out
    assert "warning" not in out
    # a measurably worse choice is set, and said so
    assert outcome("label", TASK, MODES[0], "push", "--primitive", "push_towards_centre", "--root", project.root) == 0
    out = capsys.readouterr().out.replace("\n", "")
    assert "push_towards_centre 16.0% [10.1%, 24.4%]" in out
    assert "measurably worse than regrasp_and_place (37.0% [28.2%, 46.9%])" in out
    # plain text again: the primitive goes, the comment after it stays
    assert outcome("label", TASK, MODES[0], "push", "--root", project.root) == 0
    assert read_label_entries(project.labels)[MODES[0]] == Label("push")
    assert "# outside\n" in project.labels.read_text()
    assert "measured best on inside-above-rim: regrasp_and_place 37.0%" in capsys.readouterr().out


def test_label_rejects_an_unknown_or_untried_primitive(project, outcome, capsys):
    before = project.labels.read_text()
    assert outcome("label", TASK, MODES[0], "shove", "--primitive", "push_towards_centr", "--root", project.root) == 2
    err = capsys.readouterr().err.replace("\n", "")
    assert "Did you mean 'push_towards_centre'" in err and "Known primitives: clear_and_restart, no_action" in err
    assert MODES[0] in err
    stacking = TaskPaths(project.root, "stacking")
    stacking.modes_dir.mkdir(parents=True)
    (stacking.modes_dir / "modes.json").write_text((project.modes_dir / "modes.json").read_text())
    # A push is no candidate of stacking (its container is a virtual workspace: docs/actions.md).
    assert outcome("label", "stacking", MODES[0], "push", "--primitive", "push_towards_centre", "--root", project.root) == 2
    assert "actions.candidates.stacking in params.yaml lists: no_action" in capsys.readouterr().err.replace("\n", "")
    assert project.labels.read_text() == before and not stacking.labels.exists()


def test_modes_shows_every_tried_primitive_and_flags_a_measurably_worse_label(project, outcome, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    assert outcome("modes", TASK, "--root", project.root) == 0
    out = capsys.readouterr().out
    assert "push it in (push_towards_centre)" in out and "measured corrective actions" not in out
    assert "warning" not in out
    _with_summary(project)
    assert outcome("modes", TASK, "--root", project.root) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if "push_towards_centre" in line and "%" in line]
    assert any("16.0%" in r and "[10.1%, 24.4%]" in r and " 6 " in r and "label" in r for r in rows), rows
    best = next(line for line in out.splitlines() if "regrasp_and_place" in line and "37.0%" in line)
    assert "best, recommended" in best
    warning = next(line for line in out.splitlines() if line.startswith("warning:"))
    assert warning == ("warning: mode inside-above-rim: the label's primitive push_towards_centre (16.0% [10.1%, 24.4%]) "
                       "is measurably worse than regrasp_and_place (37.0% [28.2%, 46.9%])")
    # a label within reach of the best is not flagged
    project.labels.write_text(f"{MODES[1]}:\n  action: regrasp\n  primitive: regrasp_and_place\n")
    assert outcome("modes", TASK, "--root", project.root) == 0
    assert "warning" not in capsys.readouterr().out


def test_a_label_text_is_printed_literally(project, outcome, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    _with_summary(project)
    project.labels.write_text(f"{MODES[0]}:\n  action: '[bold]push[/] it'\n  primitive: push_towards_centre\n")
    assert outcome("modes", TASK, "--root", project.root) == 0
    assert "[bold]push[/] it (push_towards_centre)" in capsys.readouterr().out


def test_predict_prints_the_measured_rate_of_the_action_it_recommends(project, tmp_path, capsys):
    meta = {"task": TASK, "project": str(project.root)}
    assert measured_action(meta, tmp_path / "elsewhere", MODES[0], "push_towards_centre")["measured"] is None
    _with_summary(project)
    found = measured_action(meta, tmp_path / "elsewhere", MODES[0], "push_towards_centre")
    assert found["measured"]["p_success"] == 0.16 and found["measured_best"]["primitive"] == "regrasp_and_place"
    assert found["actions_summary"] == str(project.actions_dir / "summary.json")
    # no project recorded: the root's summary
    assert measured_action({"task": TASK}, project.root, MODES[0], None)["measured"] is None
    result = {"model": "m.pt", "task": TASK, "kind": "classifier", "image": "scan.png",
              "probabilities": {MODES[0]: 0.7, "success": 0.3}, "mode": MODES[0], "action": "push it in",
              "primitive": "push_towards_centre", "labels": str(project.labels), "unlabelled": [], **found}
    print_prediction(result, False, Console(width=100))
    out = capsys.readouterr().out
    assert "most likely: inside-above-rim -> push it in (push_towards_centre)" in out
    assert ("measured success of push_towards_centre 16.0% [10.1%, 24.4%] of 100 judged trials, cost 6 s on "
            "inside-above-rim") in out
    assert "measured best on inside-above-rim: regrasp_and_place 37.0% [28.2%, 46.9%]" in out
    print_prediction(result, True, Console(width=100))
    printed = json.loads(capsys.readouterr().out)
    assert printed["measured"]["ci95"] == [0.101, 0.244] and printed["primitive"] == "push_towards_centre"


def test_predict_reports_the_label_primitive_and_its_rate(project, tmp_path, monkeypatch):
    """predict() end to end with a stand-in checkpoint: the labels and summary of the model's project."""
    meta = {"task": TASK, "project": str(project.root), "kind": "classifier", "classes": ["success", *MODES],
            "input_spec": {"height": 4, "width": 4}, "intrinsics": {}}
    monkeypatch.setattr(predict_module, "load_checkpoint", lambda path: (lambda x: torch.tensor([[0.0, 3.0, 1.0]]), meta))
    monkeypatch.setattr(predict_module, "model_input", lambda *args: np.zeros((1, 4, 4), np.float32))
    np.save(tmp_path / "depth.npy", np.ones((8, 8), np.float32))
    _with_summary(project)
    result = predict_module.predict(tmp_path / "m.pt", tmp_path / "depth.npy", 0.001, None, None, None, tmp_path)
    assert result["mode"] == MODES[0] and result["action"] == "push it in" and result["primitive"] == "push_towards_centre"
    assert result["measured"]["p_success"] == 0.16 and result["labels"] == str(project.labels)


def test_the_report_shows_the_measured_table_and_the_warning(project, monkeypatch):
    monkeypatch.setattr(report, "_placements_by_mode", lambda paths, catalogue, examples: {})
    monkeypatch.setattr(report, "_pictures", lambda *args: {})
    page = report.build_report(project.root, TASK, None, 2, None)
    assert "P(success)" not in page and "primitive <span class=\"primitive\">push_towards_centre</span>" in page
    _with_summary(project)
    project.labels.write_text(f"{MODES[0]}:\n  action: push <it> in\n  primitive: push_towards_centre\n")
    page = report.build_report(project.root, TASK, None, 2, None)
    edge = page[page.index(f'id="mode-{MODES[0]}"'):page.index(f'id="mode-{MODES[1]}"')]
    assert "push &lt;it&gt; in" in edge and "<it>" not in edge
    assert ('<tr class="chosen"><td class="primitive">push_towards_centre</td><td>16.0%</td><td>[10.1%, 24.4%]</td>'
            "<td>6</td><td>100</td><td>label</td></tr>") in edge
    assert "<td>37.0%</td><td>[28.2%, 46.9%]</td><td>12</td><td>100</td><td>best, recommended</td>" in edge
    assert ("warning: mode inside-above-rim: the label&#x27;s primitive push_towards_centre (16.0% [10.1%, 24.4%]) "
            "is measurably worse than regrasp_and_place (37.0% [28.2%, 46.9%])") in edge
    outside = page[page.index(f'id="mode-{MODES[1]}"'):]
    assert "66.0%" in outside and "warning" not in outside
