"""Mode discovery, stable keys, labels and the labeller's commands."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.artefacts import read_parquet, write_parquet
from pipeline.errors import InputError
from pipeline.paths import TaskPaths
from pipeline.provenance import Provenance
from schemas.features import FEATURES_V1
from schemas.modes import MODES_V1
from stages.modes.clustering import RadiusNeighbours
from stages.modes.keys import assign_keys, slug
from stages.modes.labels import read_labels, set_label
from tests.conftest import SWEEP, TASK, make_dataset, write_params


def _catalogue(paths: TaskPaths) -> dict:
    return json.loads((paths.modes_dir / "modes.json").read_text())


@pytest.mark.sim
def test_two_failure_modes_as_the_thesis_with_little_noise(built):
    catalogue = _catalogue(built)
    modes = {m["key"]: m for m in catalogue["modes"]}
    assert set(modes) == {"outside-below-rim", "inside-above-rim"}
    outside, edge = modes["outside-below-rim"]["centroid"], modes["inside-above-rim"]["centroid"]
    # "Object outside": on the ground beyond the walls; "on edge": inside, sticking out above the rim.
    assert outside["rel_xy_max"] > 1.0 and outside["ground_contact"] > 0.9 and outside["max_vertex_z_above_rim_m"] < 0
    assert edge["rel_xy_max"] < 1.0 and edge["max_vertex_z_above_rim_m"] > 0 and edge["container_contacts"] >= 1
    assert catalogue["noise_share_of_failures"] <= 0.10
    assert len(catalogue["sweep"]) == 9 and catalogue["chosen"]["score"] == max(r["score"] for r in catalogue["sweep"] if r["feasible"])
    table = read_parquet(built.modes_dir / "modes.parquet", MODES_V1)
    assert set(table.column("mode").to_pylist()) <= {"success", "noise", *modes}
    assert table.num_rows == pq.read_table(built.features).num_rows
    for mode in catalogue["modes"]:
        assert len(mode["exemplars"]) == 12
    assert (built.modes_dir / "k_distance.csv").read_text().startswith("min_samples,rank_share,distance")


@pytest.mark.sim
@pytest.mark.slow
def test_another_seed_keeps_every_key(built, tmp_path, outcome):
    reference = {m["key"] for m in _catalogue(built)["modes"]}
    fresh = make_dataset(outcome, tmp_path / "fresh", seed=1)
    assert outcome("run", "modes", "--task", TASK, "--root", fresh.root, *SWEEP) == 0
    assert {m["key"] for m in _catalogue(fresh)["modes"]} == reference  # from the slugs alone
    # With the previous catalogue in place, keys are matched by centroid.
    shutil.copy(built.modes_dir / "modes.json", fresh.modes_dir / "modes.json")
    assert outcome("run", "modes", "--task", TASK, "--root", fresh.root, *SWEEP) == 0
    changes = _catalogue(fresh)["key_changes"]
    assert changes["how"] == "matched to the previous catalogue"
    assert set(changes["kept"]) == reference and not changes["new"] and not changes["vanished"]


def test_dbscan_from_one_radius_query_labels_as_scikit_learn():
    """The sweep's DBSCAN runs on the pairs of one query at its largest eps: every smaller
    setting labels each point as scikit-learn's own DBSCAN does, border points included."""
    from sklearn.cluster import DBSCAN

    rng = np.random.default_rng(3)
    centres = rng.normal(0.0, 3.0, (4, 5))
    x = np.concatenate([rng.normal(c, s, (n, 5)) for c, s, n in zip(centres, (0.3, 0.6, 1.0, 0.2), (400, 300, 200, 100))]
                       + [rng.uniform(-6, 6, (150, 5))])
    settings = [(5, 0.35), (10, 0.61), (20, 0.9), (40, 1.27)]
    pairs = RadiusNeighbours.within(x, max(eps for _, eps in settings))
    assert pairs.n_points == len(x) and np.all(np.bincount(pairs.rows) >= 1)  # each point is its own neighbour
    for min_samples, eps in settings:
        expected = DBSCAN(eps=eps, min_samples=min_samples, algorithm="ball_tree").fit_predict(x)
        labels = pairs.dbscan(eps, min_samples)
        assert len(np.unique(expected[expected >= 0])) >= 1 and (expected < 0).any()  # a real test: modes and noise
        np.testing.assert_array_equal(labels, expected)


def test_keys_follow_previous_centroids_and_report_splits():
    previous = np.array([[0.0, 0.0], [5.0, 5.0]])
    current = np.array([[5.1, 4.9], [0.2, 0.0], [0.4, -0.3], [9.0, 9.0]])
    keys, changes = assign_keys(current, ["a", "b", "c", "old-two"], ["one", "two"], previous, 1.0, {"success"})
    assert keys[:2] == ["two", "one"]
    assert keys[2] == "c" and keys[3] == "old-two"
    assert changes.split == {"one": ["one", "c"]}
    assert changes.vanished == []
    keys, changes = assign_keys(current[:1], ["x"], ["one", "two"], previous, 1.0, set())
    assert keys == ["two"] and changes.vanished == ["one"]
    # A clash of slugs gets a suffix.
    keys, _ = assign_keys(np.zeros((2, 2)), ["same", "same"], [], np.zeros((0, 2)), 1.0, set())
    assert keys == ["same", "same-2"]


def test_slugs_use_priority_order_and_signs():
    words = {"a": ("low-a", "high-a"), "b": ("low-b", "high-b"), "c": ("low-c", "high-c")}
    assert slug({"a": 0.1, "b": -2.0, "c": 3.0}, words, 0.5) == "low-b-high-c"
    assert slug({"a": 0.1, "b": 0.2, "c": -0.3}, words, 0.5) == "low-c"


def test_no_failures_is_a_clear_report(tmp_path, outcome, capsys):
    paths = TaskPaths(tmp_path, TASK)
    write_params(tmp_path)
    rows = {c.name: [] for c in FEATURES_V1.columns}
    table = pa.table({**rows, "placement": ["e0/o0"], "episode": [0], "object": [0], "success": [True],
                      **{c.name: [0.0] for c in FEATURES_V1.columns if c.name not in ("placement", "episode", "object", "success")}})
    write_parquet(paths.features, table, FEATURES_V1, Provenance("", 0, "features", "x"))
    assert outcome("run", "modes", "--task", TASK, "--root", tmp_path) == 0
    assert "no failures" in capsys.readouterr().err
    assert _catalogue(paths)["modes"] == []


@pytest.mark.sim
def test_all_noise_is_a_clear_error(built, tmp_path, outcome, capsys):
    paths = TaskPaths(tmp_path, TASK)
    write_params(tmp_path)
    paths.dataset.mkdir(parents=True)
    shutil.copy(built.features, paths.features)
    assert outcome("run", "modes", "--task", TASK, "--root", tmp_path, "--set", "modes.min_samples=[100000]") == 2
    assert "modes.max_noise_share" in capsys.readouterr().err


def test_features_of_another_schema_version_fail_naming_the_file(tmp_path, outcome, capsys):
    paths = TaskPaths(tmp_path, TASK)
    write_params(tmp_path)
    from dataclasses import replace

    old = replace(FEATURES_V1, version=0)
    table = pa.table({c.name: pa.array([], c.type) for c in FEATURES_V1.columns})
    write_parquet(paths.features, table, old, Provenance("", 0, "features", "x"))
    assert outcome("run", "modes", "--task", TASK, "--root", tmp_path) == 2
    err = capsys.readouterr().err
    assert str(paths.features) in err.replace("\n", "") and "expected placement.features@1" in err


# --- labels -------------------------------------------------------------------------------

KEYS = ["success", "inside-above-rim", "outside-below-rim"]


def test_set_label_keeps_comments_and_order(tmp_path, repo):
    path = tmp_path / "labels.yaml"
    shutil.copy(repo / "labels" / f"{TASK}.yaml", path)
    set_label(path, KEYS, "inside-above-rim", "nudge it inward")
    text = path.read_text()
    assert "# thesis: \"object on edge\"" in text and text.index("success:") < text.index("inside-above-rim:")
    assert read_labels(path)["inside-above-rim"] == "nudge it inward"
    with pytest.raises(InputError, match="Did you mean 'inside-above-rim'"):
        set_label(path, KEYS, "inside-abov-rim", "x")
    with pytest.raises(InputError, match="empty"):
        set_label(path, KEYS, "success", "  ")


@pytest.mark.parametrize(("text", "message"), [("a: [unclosed", "not valid YAML"), ("- a\n- b\n", "expected a mapping"),
                                               ("success: ''\n", "expected a non-empty corrective action")])
def test_bad_labels_files(tmp_path, text, message):
    (tmp_path / "l.yaml").write_text(text)
    with pytest.raises(InputError, match=message):
        read_labels(tmp_path / "l.yaml")


@pytest.mark.sim
def test_labels_stage_fails_on_orphans_or_warns(built, tmp_path, outcome, capsys):
    root = tmp_path
    write_params(root)
    paths = TaskPaths(root, TASK)
    shutil.copytree(built.modes_dir, paths.modes_dir)
    paths.labels.parent.mkdir()
    paths.labels.write_text("success: no action\nvanished-mode: do something\ninside-above-rim: push\n")
    assert outcome("run", "labels", "--task", TASK, "--root", root) == 2
    err = capsys.readouterr().err
    assert "vanished-mode" in err and "outside-below-rim" in err
    assert outcome("run", "labels", "--task", TASK, "--root", root, "--set", "labels.orphans=warn") == 0
    err = capsys.readouterr().err
    assert "orphaned labels" in err and "unlabelled modes" in err
    actions = json.loads((paths.modes_dir / "actions.json").read_text())
    assert actions["orphans"] == ["vanished-mode"] and actions["unlabelled"] == ["outside-below-rim"]
    assert actions["actions"]["inside-above-rim"] == "push"


@pytest.mark.sim
def test_modes_and_label_commands(built, tmp_path, outcome, capsys):
    root = tmp_path
    paths = TaskPaths(root, TASK)
    shutil.copytree(built.modes_dir, paths.modes_dir)
    assert outcome("modes", TASK, "--root", root) == 0
    out = capsys.readouterr().out
    assert "inside-above-rim" in out and "UNLABELLED" in out
    assert outcome("label", TASK, "inside-above-rim", "push towards the centre", "--root", root) == 0
    assert read_labels(paths.labels) == {"inside-above-rim": "push towards the centre"}
    assert outcome("label", TASK, "nope", "x", "--root", root) == 2
    assert "Known modes: success" in capsys.readouterr().err
