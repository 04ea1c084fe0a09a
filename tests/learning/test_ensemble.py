"""Ensembles of trained classifiers: assembled from checkpoints, scored, loaded like any model."""

from __future__ import annotations

import json

import pytest
import torch
from pydantic import ValidationError

from pipeline.errors import ConfigError, StageError
from stages.learning.ensemble import _check_agreement
from stages.learning.train import TrainParams
from stages.models.checkpoint import load_checkpoint
from stages.models.zoo import InputSpec, create_model, list_models
from tests.conftest import write_params
from tests.models.test_models import synthetic_preprocessed

TASK = "cuboid_placement_single"
CHANNELS = ("gx", "gy", "magnitude", "depth")


def _settings(tmp_path) -> list[str]:
    variants = f"train.variants={{raw: {{task: {TASK}, model: cnn_small, channels: [gx, depth]}}}}"
    ensembles = f"train.ensembles={{both: {{task: {TASK}, members: [{TASK}, raw]}}}}"
    return ["--root", tmp_path, "--set", variants, "--set", ensembles, "--set", "train.epochs=4",
            "--set", "train.validation_share=0.2", "--set", "train.threads=1", "--set", "train.learning_rate=0.01",
            "--set", "train.batch_size=32", "--set", "evaluate.timing_runs=5"]


def test_an_ensemble_averages_its_members_probabilities_on_their_own_channels(tmp_path, outcome, capsys):
    write_params(tmp_path)
    synthetic_preprocessed(tmp_path / "datasets" / TASK / "preprocessed", 300, channels=CHANNELS)
    settings = _settings(tmp_path)
    assert outcome("run", "train", "--task", TASK, *settings) == 0
    assert outcome("run", "train", "--task", TASK, "--variant", "raw", *settings) == 0
    assert outcome("run", "ensemble", "--task", TASK, "--variant", "both", *settings) == 0
    folder = tmp_path / "models" / TASK / "ensembles" / "both"
    model, meta = load_checkpoint(folder / "model.pt")
    assert meta["model_name"] == "ensemble" and meta["kind"] == "classifier"
    assert meta["input_spec"]["channels"] == ["gx", "gy", "magnitude", "depth"]  # the union, in order of appearance
    assert [m["name"] for m in meta["ensemble"]] == [TASK, "raw"]

    own, _ = load_checkpoint(tmp_path / "models" / TASK / "model.pt")
    raw, _ = load_checkpoint(tmp_path / "models" / TASK / "variants" / "raw" / "model.pt")
    x = torch.randn(5, 4, 32, 32)
    with torch.inference_mode():
        mean = (torch.softmax(own(x[:, [0, 1, 2]]), 1) + torch.softmax(raw(x[:, [0, 3]]), 1)) / 2
        assert torch.allclose(torch.softmax(model(x), 1), mean, atol=1e-6)

    assert outcome("run", "evaluate", "--task", TASK, "--variant", "both", *settings) == 0
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["variant"] == "both" and metrics["validation"]["images"] == meta["images"]["validation"]
    assert metrics["validation"]["top1_accuracy"] >= 0.9
    assert f"mean probabilities of {TASK} (cnn_small), raw (cnn_small)" in (folder / "MODEL_CARD.md").read_text()
    capsys.readouterr()
    assert outcome("run", "ensemble", "--task", TASK, *settings) != 0
    assert "needs --variant NAME, an ensemble of train.ensembles (defined: both)" in capsys.readouterr().err
    assert outcome("run", "train", "--task", TASK, "--variant", "both", *settings) != 0
    assert "'both' is an ensemble: outcome run ensemble" in capsys.readouterr().err
    assert outcome("run", "train", "--task", TASK, *settings, "--set", f"tasks.{TASK}.train.model=ensemble") != 0
    assert f"tasks.{TASK}.train.model = 'ensemble': that model is assembled" in capsys.readouterr().err


def test_an_ensemble_of_a_missing_member_says_which_to_train(tmp_path, outcome, capsys):
    write_params(tmp_path)
    assert outcome("run", "ensemble", "--task", TASK, "--variant", "both", *_settings(tmp_path)) != 0
    err = capsys.readouterr().err
    assert "model.pt: missing" in err and f"train the ensemble member {TASK!r} first" in err


def _meta(**changes) -> dict:
    meta = {"kind": "classifier", "classes": ["success", "a"], "data": {"preprocessed": "ab12"},
            "preprocess": {"bitmap": {"bit_depth": 8}, "channels": ["gx", "gy", "magnitude"]}, "plane_removal": {},
            "intrinsics": {"fx": 580.0}, "input_spec": {"height": 128, "width": 128},
            "params": {"validation_share": 0.05, "split_seed": 0}}
    return {**meta, **changes}


@pytest.mark.parametrize("changes, message", [
    ({"classes": ["success", "b"]}, "differ in the classes"),
    ({"data": {"preprocessed": "cd34"}}, "differ in the preprocessed images"),
    ({"preprocess": {"bitmap": {"bit_depth": 16}, "channels": ["gx", "gy", "magnitude"]}}, "differ in the bitmap and crop"),
    ({"input_spec": {"height": 64, "width": 64}}, "read images of (128, 128) and (64, 64) px"),
    ({"params": {"validation_share": 0.1, "split_seed": 0}}, "trained on other splits"),
    ({"kind": "segmenter"}, "is a segmenter"),
])
def test_members_that_disagree_are_refused_naming_both(changes, message):
    with pytest.raises(StageError, match="'one'|'two'") as error:
        _check_agreement(["one", "two"], [_meta(), _meta(**changes)])
    assert message in str(error.value)


def test_a_segmenter_is_named_as_such_wherever_it_stands():
    segmenter = _meta(kind="segmenter", classes=["background", "container", "success", "a"])
    with pytest.raises(StageError, match="member 'one' is a segmenter"):
        _check_agreement(["one", "two"], [segmenter, _meta()])


def test_members_agree_whatever_else_the_preprocessing_records():
    other_channels = _meta(preprocess={"bitmap": {"bit_depth": 8}, "channels": ["gx", "gy", "depth"], "other": 1})
    _check_agreement(["one", "two"], [_meta(), other_channels])


def test_ensemble_params_name_the_bad_member():
    variants = {"raw": {"task": "stacking", "model": "cnn_small", "channels": ["gx", "depth"]},
                "other": {"task": "clutter_placement", "model": "cnn_small"}}
    TrainParams(variants=variants, ensembles={"e": {"task": "stacking", "members": ["stacking", "raw"]}})
    with pytest.raises(ValidationError, match=r"ensembles.e.members: 'other' is neither 'stacking'"):
        TrainParams(variants=variants, ensembles={"e": {"task": "stacking", "members": ["stacking", "other"]}})
    with pytest.raises(ValidationError, match="names a model twice"):
        TrainParams(variants=variants, ensembles={"e": {"task": "stacking", "members": ["raw", "raw"]}})
    with pytest.raises(ValidationError, match="at least 2"):
        TrainParams(variants=variants, ensembles={"e": {"task": "stacking", "members": ["raw"]}})
    with pytest.raises(ValidationError, match="the name is a variant's too"):
        TrainParams(variants=variants, ensembles={"raw": {"task": "stacking", "members": ["stacking", "raw"]}})


def test_the_ensemble_model_is_assembled_not_trained():
    assert "ensemble" in list_models() and "ensemble" not in list_models(trainable=True)
    with pytest.raises(ConfigError, match="assembles one from trained models"):
        create_model("ensemble", num_classes=3)
    with pytest.raises(ConfigError, match="reads channels \\['depth'\\]"):
        create_model("ensemble", num_classes=3, input_spec=InputSpec(channels=("gx", "gy")),
                     members=[{"model": "cnn_small", "channels": ["gx"]}, {"model": "cnn_small", "channels": ["depth"]}])
