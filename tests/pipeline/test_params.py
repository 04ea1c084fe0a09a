"""Parameter validation: bad values stop before any work, naming the key and the range."""

from __future__ import annotations

import pytest
import yaml

from pipeline.errors import ConfigError
from pipeline.params import ParamsView, UndeclaredParamError, apply_overrides, params_hash, parse_override
from stages.catalogue import load_project_params, project_params_model


def test_defaults_are_the_thesis_scale(repo):
    params = load_project_params(repo / "params.yaml")
    task = params.tasks.cuboid_placement
    assert task.episodes == 10_000
    assert task.container_scale == (0.7, 1.3)
    assert task.n_objects == (1, 5)
    assert task.object_size_m == (0.1, 0.3)
    assert task.drop_offset_widths == 2.0


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("tasks.cuboid_placement.episodes=-5", "tasks.cuboid_placement.episodes = -5: Input should be greater than or equal to 1"),
        ("tasks.cuboid_placement.object_size_m=[0.3, 0.1]", "min 0.3 is above max 0.1"),
        ("tasks.cuboid_placement.container_scale=[0.0, 1.0]", "must lie within [0.001, 100.0]"),
        ("simulate.physics.timestep_s=0", "simulate.physics.timestep_s = 0: Input should be greater than 0"),
        ("tasks.cuboid_placement.episods=5", "tasks.cuboid_placement.episods: unknown key. Did you mean 'episodes'?"),
        ("simulat.seed=1", "simulat: unknown key. Did you mean 'simulate'?"),
        ("tasks.cuboid_placment.episodes=5", "Did you mean 'cuboid_placement'"),
    ],
)
def test_bad_values_name_key_and_range(repo, override, expected):
    with pytest.raises(ConfigError) as error:
        load_project_params(repo / "params.yaml", [override])
    assert expected in str(error.value)


def test_several_errors_are_reported_together(repo):
    with pytest.raises(ConfigError) as error:
        load_project_params(repo / "params.yaml", ["simulate.seed=-1", "features.bounds_tolerance_m=1"])
    assert "simulate.seed" in str(error.value) and "features.bounds_tolerance_m" in str(error.value)


def test_overrides_parse_yaml_values():
    assert parse_override("a.b=[1, 2]") == (["a", "b"], [1, 2])
    assert apply_overrides({"a": {"b": 1}}, ["a.c=x"]) == {"a": {"b": 1, "c": "x"}}
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        parse_override("novalue")


def test_params_hash_tracks_values(repo):
    a = load_project_params(repo / "params.yaml")
    b = load_project_params(repo / "params.yaml", ["simulate.seed=1"])
    assert params_hash(a.simulate) != params_hash(b.simulate)
    assert params_hash(a.simulate) == params_hash(load_project_params(repo / "params.yaml").simulate)


def test_sections_are_frozen(repo):
    params = load_project_params(repo / "params.yaml")
    with pytest.raises(Exception):
        params.simulate.seed = 3  # type: ignore[misc]


def test_cli_stops_before_work_with_non_zero_exit(tiny_root, outcome, capsys):
    status = outcome("run", "simulate", "--task", "cuboid_placement", "--root", tiny_root,
                     "--set", "tasks.cuboid_placement.n_objects=[5, 1]")
    assert status == 2
    assert "tasks.cuboid_placement.n_objects" in capsys.readouterr().err
    assert not (tiny_root / "datasets").exists()


def test_unknown_task_and_stage_suggest_names(tiny_root, outcome, capsys):
    assert outcome("run", "simulate", "--task", "cuboid_placment", "--root", tiny_root) == 2
    assert "Did you mean 'cuboid_placement'" in capsys.readouterr().err
    assert outcome("run", "simulat", "--task", "cuboid_placement", "--root", tiny_root) == 2
    assert "Did you mean 'simulate'" in capsys.readouterr().err


def test_params_file_that_is_not_yaml(tmp_path, outcome, capsys):
    (tmp_path / "params.yaml").write_text("simulate: [unclosed\n")
    assert outcome("run", "simulate", "--task", "cuboid_placement", "--root", tmp_path) == 2
    assert "not valid YAML" in capsys.readouterr().err


def test_every_default_validates():
    model = project_params_model()
    assert yaml.safe_dump(model().model_dump(mode="json"))


def test_a_params_view_gives_the_declared_keys_and_refuses_the_rest(repo):
    params = load_project_params(repo / "params.yaml")
    view = ParamsView(params, ("render", "simulate.seed", "tasks.stacking.train", "train.variants.stacking_resnet"),
                      owner="stage 'x'")
    assert view.render is params.render and view.simulate.seed == params.simulate.seed
    assert view.tasks.stacking.train is params.tasks.stacking.train
    assert view.train.variants["stacking_resnet"] is params.train.variants["stacking_resnet"]
    assert "stacking_resnet" in view.train.variants
    for read in (lambda: view.simulate.physics, lambda: view.preprocess, lambda: view.tasks.stacking.episodes,
                 lambda: view.train.epochs, lambda: view.train.variants["stacking_raw_depth"],
                 lambda: "stacking_raw_depth" in view.train.variants):
        with pytest.raises(UndeclaredParamError, match="stage 'x' read params key"):
            read()
    dumped = view.model_dump()
    assert dumped["simulate"] == {"seed": params.simulate.seed} and set(dumped) == {"render", "simulate", "tasks", "train"}
    assert dumped["tasks"] == {"stacking": {"train": params.tasks.stacking.train.model_dump(mode="json")}}
    # what a stage records of the keys it read is what it was given
    assert params_hash(view.simulate) == params_hash({"seed": params.simulate.seed})
