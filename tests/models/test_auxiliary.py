"""Auxiliary geometry targets (stages/models/auxiliary.py): scaling, the shared-feature head, the train stage."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
import torch

from pipeline.artefacts import write_parquet
from pipeline.errors import ConfigError, StageError
from pipeline.provenance import Provenance
from stages.models.auxiliary import CLIP_SD, AuxiliaryHead, auxiliary_targets
from stages.models.trainer import TrainConfig, fit
from stages.models.zoo import InputSpec, create_model
from stages.tasks import TASKS
from tests.conftest import write_params
from tests.models.test_models import synthetic_preprocessed

TASK = "cuboid_placement_single"


def _features(episodes: np.ndarray, rel_z: np.ndarray) -> pa.Table:
    """A features table of the task's schema: one placement per episode, ``rel_z`` given, the rest zero."""
    schema = TASKS.get(TASK).features_schema.arrow()
    columns = {}
    for field in schema:
        if field.name == "episode":
            columns[field.name] = pa.array(episodes, pa.int64())
        elif field.name == "rel_z":
            columns[field.name] = pa.array(rel_z, pa.float64())
        elif field.name == "placement":
            columns[field.name] = pa.array([f"e{e}/o0" for e in episodes])
        elif field.name == "success":
            columns[field.name] = pa.array(np.zeros(len(episodes), bool))
        else:
            columns[field.name] = pa.array(np.zeros(len(episodes)), field.type)
    return pa.table(columns, schema=schema)


def test_targets_are_standardised_on_the_training_images_and_clipped():
    episodes = np.arange(10)
    table = _features(episodes, np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 1000.0]))
    train = episodes < 9  # the outlier is a validation image: it must not move the scaling
    targets = auxiliary_targets(table, episodes[::-1], ("rel_z", "tilt_deg"), train[::-1], "features.parquet")
    assert targets.names == ("rel_z", "tilt_deg")
    assert targets.mean[0] == pytest.approx(4.0) and targets.scale[0] == pytest.approx(np.std(np.arange(9.0)))
    assert targets.scale[1] == 1.0  # a constant feature: scale 1, target 0
    values = targets.values.numpy()
    assert values[0, 0] == CLIP_SD  # episode 9 (first, reversed) clipped
    assert values[-1, 0] == pytest.approx(-4.0 / np.std(np.arange(9.0)))
    assert np.all(values[:, 1] == 0.0)


def test_bad_targets_name_the_key_and_what_exists():
    episodes = np.arange(4)
    table = _features(episodes, np.zeros(4))
    with pytest.raises(ConfigError, match=r"aux_features: \['nope'\] are not numeric features of f.parquet \(have: rel_x"):
        auxiliary_targets(table, episodes, ("nope",), np.ones(4, bool), "f.parquet")
    with pytest.raises(ConfigError, match="'placement'"):
        auxiliary_targets(table, episodes, ("placement",), np.ones(4, bool), "f.parquet")
    with pytest.raises(StageError, match=r"no features for episodes \[7\]"):
        auxiliary_targets(table, np.array([0, 7]), ("rel_z",), np.ones(2, bool), "f.parquet")
    twice = pa.concat_tables([table, table])
    with pytest.raises(StageError, match="several placements per episode"):
        auxiliary_targets(twice, episodes, ("rel_z",), np.ones(4, bool), "f.parquet")


def test_the_head_regresses_from_the_classifiers_pooled_features():
    """Trained on its loss alone, the head (with the backbone) learns a quantity the images show."""
    torch.manual_seed(0)
    spec = InputSpec(channels=("gx",), height=16, width=16)
    model = create_model("cnn_small", num_classes=2, input_spec=spec)
    head = AuxiliaryHead(model, 1)
    x = torch.rand(256, 1, 16, 16)
    target = (x.mean(dim=(1, 2, 3), keepdim=False)[:, None] - 0.5) * 20  # the image's brightness, standardised-ish
    optimiser = torch.optim.Adam(list(model.parameters()) + list(head.parameters()), lr=3e-3)
    model.train()
    model(x)
    first = float(head.loss(target).detach())
    for _ in range(150):
        model(x)
        loss = head.loss(target)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    assert float(loss.detach()) < 0.2 * first
    head.detach()
    linear = [m for m in model.modules() if isinstance(m, torch.nn.Linear)][-1]
    assert not linear._forward_pre_hooks  # the classifier runs on alone


def test_fit_with_targets_changes_training_but_not_the_checkpointed_model():
    spec = InputSpec(channels=("gx",), height=16, width=16)
    generator = torch.Generator().manual_seed(0)
    x, y = torch.rand(96, 1, 16, 16, generator=generator), torch.arange(96) % 2
    targets = torch.randn(96, 2, generator=generator)
    config = TrainConfig(epochs=2, batch_size=32, patience=5, aux_weight=1.0)
    states = []
    for aux in (None, targets):
        torch.manual_seed(0)
        model = create_model("cnn_small", num_classes=2, input_spec=spec)
        fit(model, (x, y), (x[:16], y[:16]), config, aux_train=aux)
        states.append(model.state_dict())
    assert states[0].keys() == states[1].keys()  # the head is not part of the model
    assert any(not torch.equal(states[0][k], states[1][k]) for k in states[0])  # but it shaped the weights


def test_train_stage_regresses_the_named_features(tmp_path, outcome, capsys):
    write_params(tmp_path)
    synthetic_preprocessed(tmp_path / "datasets" / TASK / "preprocessed", 120)
    common = ["--root", tmp_path, "--set", "train.epochs=2", "--set", "train.validation_share=0.2",
              "--set", "train.threads=1", "--set", "train.batch_size=32"]
    aux = ["--set", f"tasks.{TASK}.train.aux_features=[rel_z]"]
    assert outcome("run", "train", "--task", TASK, *common, *aux) != 0
    assert f"datasets/{TASK}/features.parquet: missing; tasks.{TASK}.train.aux_features needs" in capsys.readouterr().err
    episodes = np.arange(120)
    write_parquet(tmp_path / "datasets" / TASK / "features.parquet", _features(episodes, episodes % 3 / 2.0),
                  TASKS.get(TASK).features_schema, Provenance("", 0, "features", "test"))
    assert outcome("run", "train", "--task", TASK, *common, *aux) == 0
    payload = torch.load(tmp_path / "models" / TASK / "model.pt", map_location="cpu", weights_only=True)
    assert payload["auxiliary"]["features"] == ["rel_z"] and payload["auxiliary"]["mean"][0] == pytest.approx(0.5, abs=0.05)
    assert "rel_z" in capsys.readouterr().err  # the summary names the targets
