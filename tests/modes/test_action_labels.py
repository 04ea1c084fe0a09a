"""Labels that name a corrective-action primitive: the YAML form, the labels check against the
registry and the task's candidates, and the measured rates shown beside the labeller's choice.
Built by hand (a catalogue, a summary, a labels file): no simulation."""

from __future__ import annotations

import json

import pytest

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


@pytest.fixture
def project(tmp_path) -> TaskPaths:
    """A root with params.yaml, a two-mode catalogue and labels of both forms (no summary yet)."""
    write_params(tmp_path)
    paths = TaskPaths(tmp_path, TASK)
    paths.modes_dir.mkdir(parents=True)
    write_catalogue(paths.modes_dir / "modes.json", {
        "counts": {"placements": 1000, "failures": 900, "success": 100, "noise": 10},
        "modes": [{"key": key, "size": size, "share_of_failures": size / 900, "exemplars": [],
                   "sets_apart": [{"feature": "rel_xy_max", "difference_sd": sd}]}
                  for key, size, sd in ((MODES[0], 300, -1.0), (MODES[1], 590, 1.0))]})
    paths.labels.parent.mkdir(parents=True)
    paths.labels.write_text("# labels\nsuccess: no action\n# on edge\ninside-above-rim:\n  action: push it in\n"
                            "  primitive: push_towards_centre\n# outside\noutside-below-rim: regrasp and place\n")
    return paths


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
