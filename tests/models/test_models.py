"""The model registry, training, checkpoints and evaluation on small synthetic image sets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import torch

from pipeline.artefacts import read_parquet, write_parquet
from pipeline.atomic import write_manifest
from pipeline.errors import InputError, SchemaError
from pipeline.provenance import Provenance
from schemas.depth import CLASSES_V1, PREPROCESSED_V1
from stages.models.checkpoint import load_checkpoint, save_checkpoint
from stages.models.data import PreprocessedDataset
from stages.models.metrics import classification_scores, wilson
from stages.models.split import validation_mask
from stages.models.trainer import flip_horizontally, recalibrate_batch_norm
from stages.models.zoo import InputSpec, create_model, list_models
from tests.conftest import write_params

MODES = ["success", "inside-above-rim", "outside-below-rim"]


@pytest.mark.parametrize("name", list_models(trainable=True))
def test_every_registered_model_runs_on_its_input_spec(name):
    spec = InputSpec(height=64, width=64)
    model = create_model(name, num_classes=4, input_spec=spec).eval()
    with torch.inference_mode():
        out = model(torch.randn(2, len(spec.channels), spec.height, spec.width))
    assert torch.isfinite(out).all()
    assert out.shape == ((2, 4) if model.kind == "classifier" else (2, 4, 64, 64))
    assert model.input_spec == spec and model.num_classes == 4


def test_per_mode_intervals_are_wilson_intervals_of_the_counts():
    truth = np.array([0] * 90 + [1] * 10)
    pred = np.array([0] * 88 + [1] * 2 + [1] * 5 + [0] * 5)
    row = classification_scores(truth, pred, ["success", "rare"])["per_mode"]["rare"]
    assert (row["support"], row["predicted"], row["recall"]) == (10, 7, 0.5)
    assert row["recall_interval"] == [round(v, 4) for v in wilson(5, 10)] == [0.2366, 0.7634]
    assert row["precision_interval"] == [round(v, 4) for v in wilson(5, 7)]


def test_unknown_model_suggests_names():
    from pipeline.errors import ConfigError

    with pytest.raises(ConfigError, match="Did you mean 'cnn_small'"):
        create_model("cnn_smal", num_classes=2)


def test_split_is_five_percent_and_stable_as_data_grows():
    small, large = validation_mask(np.arange(2000), 0.05, 0), validation_mask(np.arange(8000), 0.05, 0)
    assert np.array_equal(small, large[:2000])
    assert 0.04 < large.mean() < 0.06
    assert not np.array_equal(large, validation_mask(np.arange(8000), 0.05, 1))


def test_flip_negates_the_horizontal_gradient():
    x = torch.arange(2 * 3 * 2 * 2, dtype=torch.float32).reshape(2, 3, 2, 2)
    flipped, _ = flip_horizontally(x.clone(), torch.zeros(2, dtype=torch.long), ("gx", "gy", "magnitude"), "classifier")
    assert torch.equal(flipped[:, 0], -torch.flip(x[:, 0], dims=[-1]))
    assert torch.equal(flipped[:, 1], torch.flip(x[:, 1], dims=[-1]))


def test_batch_norm_recalibration_averages_the_training_images():
    """After recalibration the running statistics are those of the images, not a trailing EMA."""
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.BatchNorm2d(3), torch.nn.Conv2d(3, 2, 1))
    x = torch.randn(300, 3, 4, 4) * torch.tensor([1.0, 2.0, 0.5])[:, None, None] + torch.tensor([3.0, -1.0, 0.0])[:, None, None]
    model[0].running_mean.fill_(100.0)  # stale statistics, as after a fast change of the weights
    recalibrate_batch_norm(model, x, batch_size=100, device="cpu", max_images=300)
    assert torch.allclose(model[0].running_mean, x.mean(dim=(0, 2, 3)), atol=1e-4)
    assert torch.allclose(model[0].running_var, x.var(dim=(0, 2, 3)), rtol=0.02)
    assert model[0].momentum == 0.1 and model.training


def synthetic_preprocessed(folder: Path, n: int, size: int = 32, seed: int = 0,
                           channels: tuple[str, ...] = ("gx", "gy", "magnitude"), signal: tuple[str, ...] | None = None) -> None:
    """Images whose mode is where a bright square sits (left, middle, right) in the ``signal``
    channels (default: all); masks to match."""
    rng = np.random.default_rng(seed)
    rows = []
    lit = [channels.index(c) for c in (signal or channels)]
    for episode in range(n):
        mode = episode % 3
        x = rng.normal(0, 0.1, (len(channels), size, size)).astype("<f4")
        mode_map = np.zeros((size, size), np.uint8)
        mode_map[size // 4 :, :] = 1  # "container" band
        c0 = 2 + mode * (size // 3)
        x[lit, 10:18, c0 : c0 + 6] += 0.8
        mode_map[10:18, c0 : c0 + 6] = 2 + mode
        rows.append({"episode": episode, "input": x.tobytes(), "input_shape": list(x.shape), "input_dtype": "<f4",
                     "channels": ",".join(channels), "mode_map": mode_map.tobytes(), "mode_map_shape": [size, size],
                     "image_class": 2 + mode, "image_mode": MODES[mode], "n_objects": 1, "crop_u_px": 0, "crop_v_px": 0,
                     "crop_width_px": size, "crop_height_px": size, "valid_share": 1.0})
    provenance = Provenance("", 0, "preprocess", "test")
    write_parquet(folder / "shard-00000.parquet", pa.Table.from_pylist(rows), PREPROCESSED_V1, provenance)
    classes = pa.table({"class_index": [0, 1, 2, 3, 4], "name": ["background", "container", *MODES],
                        "kind": ["background", "container", "mode", "mode", "mode"], "placements": [0, 0, n // 3, n // 3, n // 3]})
    write_parquet(folder / "classes.parquet", classes, CLASSES_V1, provenance)
    write_manifest(folder)  # as the preprocess stage leaves it


@pytest.fixture
def synthetic_root(tmp_path):
    write_params(tmp_path)
    for task in ("cuboid_placement_single", "cuboid_placement"):
        synthetic_preprocessed(tmp_path / "datasets" / task / "preprocessed", 600)
    return tmp_path


def test_dataset_reads_images_and_pixel_targets(synthetic_root):
    folder = synthetic_root / "datasets" / "cuboid_placement" / "preprocessed"
    images = PreprocessedDataset(folder, target="image")
    assert len(images) == 600 and images.classes == MODES and images.channels == ("gx", "gy", "magnitude")
    x, y = images[4]
    assert x.shape == (3, 32, 32) and x.dtype == torch.float32 and int(y) == 1
    pixels = PreprocessedDataset(folder, target="pixels")
    assert pixels.classes[:2] == ["background", "container"] and pixels[0][1].shape == (32, 32)


@pytest.mark.parametrize(("task", "key", "floor"), [("cuboid_placement_single", "top1_accuracy", 0.95),
                                                     ("cuboid_placement", "presence_accuracy", 0.9)])
def test_train_and_evaluate_stages(synthetic_root, outcome, capsys, monkeypatch, task, key, floor):
    common = ["--root", synthetic_root, "--set", "train.epochs=10", "--set", "train.validation_share=0.2", "--set", "train.threads=1",
              "--set", "train.learning_rate=0.01", "--set", "train.batch_size=32",
              "--set", "train.device=cpu"]
    assert outcome("run", "train", "--task", task, *common) == 0
    checkpoint = synthetic_root / "models" / task / "model.pt"
    payload = torch.load(checkpoint, map_location="cpu", weights_only=True)
    assert payload["model_name"] == ("cnn_small" if task.endswith("single") else "unet_small")
    assert payload["input_spec"]["channels"] == ["gx", "gy", "magnitude"] and payload["params"]["epochs"] == 10
    assert list(payload["data"]) == [f"datasets/{task}/preprocessed"]
    assert outcome("run", "evaluate", "--task", task, "--root", synthetic_root) == 0
    metrics = json.loads((synthetic_root / "models" / task / "metrics.json").read_text())
    assert metrics["validation"][key] >= floor
    assert 0 < metrics["inference_ms_per_image_1_core"] < 1000
    card = (synthetic_root / "models" / task / "MODEL_CARD.md").read_text()
    assert "inference" in card and payload["model_name"] in card
    per_mode = (metrics["validation"] if key == "top1_accuracy" else metrics["validation"]["pixels"])["per_mode"]
    for mode, row in per_mode.items():
        if row["support"]:
            low, high = row["recall_interval"]
            assert low <= row["recall"] <= high, mode
            assert f"| validation | {mode} | {row['recall']:.3f} [{low:.3f}, {high:.3f}] | {row['support']} |" in card
    monkeypatch.setenv("COLUMNS", "200")
    capsys.readouterr()
    assert outcome("scores", "--root", synthetic_root, "--task", task, "--per-mode") == 0
    assert "recall [95 %]" in capsys.readouterr().out
    assert (synthetic_root / "models" / task / "confusion.csv").read_text().startswith("actual,predicted,count")


def test_a_model_variant_trains_on_its_channels_into_a_folder_of_its_own(tmp_path, outcome, capsys):
    task = "cuboid_placement_single"
    write_params(tmp_path)
    # The modes show only in the raw-depth channel: a variant reading it must learn them.
    synthetic_preprocessed(tmp_path / "datasets" / task / "preprocessed", 300, channels=("gx", "gy", "magnitude", "depth"),
                           signal=("depth",))
    variants = f"train.variants={{raw: {{task: {task}, model: cnn_small, channels: [gx, gy, depth]}}}}"
    common = ["--root", tmp_path, "--set", variants, "--set", "train.ensembles={}", "--set", "train.epochs=10",
              "--set", "train.validation_share=0.2", "--set", "train.threads=1", "--set", "train.learning_rate=0.01", "--set", "train.batch_size=32"]
    assert outcome("run", "train", "--task", task, "--variant", "raw", *common) == 0
    folder = tmp_path / "models" / task / "variants" / "raw"
    payload = torch.load(folder / "model.pt", map_location="cpu", weights_only=True)
    assert payload["input_spec"]["channels"] == ["gx", "gy", "depth"] and payload["variant"] == "raw"
    assert not (tmp_path / "models" / task / "model.pt").exists()  # the task's own model is untouched
    assert outcome("run", "evaluate", "--task", task, "--variant", "raw", *common[:6]) == 0
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["variant"] == "raw" and metrics["input_channels"] == ["gx", "gy", "depth"]
    assert metrics["validation"]["top1_accuracy"] >= 0.95
    assert "(variant raw)" in (folder / "MODEL_CARD.md").read_text()
    # A variant's own seed: the same model from other initial weights.
    twin = f"train.variants.raw_1={{task: {task}, model: cnn_small, channels: [gx, gy, depth], seed: 1}}"
    assert outcome("run", "train", "--task", task, "--variant", "raw_1", *common, "--set", twin) == 0
    other = torch.load(folder.parent / "raw_1" / "model.pt", map_location="cpu", weights_only=True)
    assert payload["seed"] == 0 and other["seed"] == 1
    assert not torch.equal(payload["state_dict"]["head.3.weight"], other["state_dict"]["head.3.weight"])
    capsys.readouterr()
    # Bad names fail before any training, saying what exists.
    assert outcome("run", "train", "--task", task, "--variant", "nope", *common) != 0
    assert "not in train.variants (defined: raw)" in capsys.readouterr().err
    assert outcome("run", "train", "--task", "cuboid_placement", "--variant", "raw", *common) != 0
    assert "is a model of task 'cuboid_placement_single'" in capsys.readouterr().err
    assert outcome("run", "features", "--task", task, "--variant", "raw", "--root", tmp_path) != 0
    assert "takes no --variant" in capsys.readouterr().err


def test_a_channel_the_preprocessed_inputs_lack_is_named(tmp_path):
    folder = tmp_path / "preprocessed"
    synthetic_preprocessed(folder, 6)
    with pytest.raises(SchemaError, match="hold channels gx,gy,magnitude, not depth; add them to tasks.<task>.preprocess.channels"):
        PreprocessedDataset(folder, target="image", channels=("gx", "gy", "depth"))
    picked = PreprocessedDataset(folder, target="image", channels=("magnitude", "gx"))
    every = PreprocessedDataset(folder, target="image")
    assert picked.channels == ("magnitude", "gx") and torch.equal(picked.x[:, 0], every.x[:, 2])


def test_checkpoint_of_another_preprocessing_version_is_refused(tmp_path):
    model = create_model("cnn_small", num_classes=2, input_spec=InputSpec(preprocessing_version=0, height=32, width=32))
    save_checkpoint(tmp_path / "old.pt", model, ["a", "b"], {})
    with pytest.raises(InputError, match="preprocessing version 0"):
        load_checkpoint(tmp_path / "old.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="not a readable"):
        load_checkpoint(tmp_path / "junk.pt")


def test_a_kept_subset_of_episodes_reads_the_same_images_as_the_whole_folder(tmp_path):
    folder = tmp_path / "preprocessed"
    synthetic_preprocessed(folder, 40)
    # A second shard whose images have no image-level class (none or several judged objects).
    second = read_parquet(folder / "shard-00000.parquet", PREPROCESSED_V1).to_pylist()
    for row in second:
        row["episode"] += 100
        row["image_class"] = None if row["episode"] % 2 else row["image_class"]
    write_parquet(folder / "shard-00001.parquet", pa.Table.from_pylist(second, schema=PREPROCESSED_V1.arrow()),
                  PREPROCESSED_V1, Provenance("", 0, "preprocess", "test"))
    write_manifest(folder)
    for target in ("image", "pixels"):
        every = PreprocessedDataset(folder, target=target, channels=("magnitude", "gx"))
        kept = PreprocessedDataset(folder, target=target, channels=("magnitude", "gx"), keep_episodes=lambda e: e % 3 == 0)
        mask = torch.from_numpy(every.episodes % 3 == 0)
        assert len(kept) == int(mask.sum()) > 0 and (kept.episodes % 3 == 0).all()
        assert torch.equal(kept.x, every.x[mask]) and torch.equal(kept.y, every.y[mask])
    assert len(PreprocessedDataset(folder, target="image")) == 40 + 20  # the unlabelled images left out
    assert len(PreprocessedDataset(folder, target="pixels")) == 80


def test_an_input_of_the_wrong_size_is_named(tmp_path):
    folder = tmp_path / "preprocessed"
    synthetic_preprocessed(folder, 4)
    rows = read_parquet(folder / "shard-00000.parquet", PREPROCESSED_V1).to_pylist()
    rows[2]["input"] = rows[2]["input"][:-4]
    write_parquet(folder / "shard-00000.parquet", pa.Table.from_pylist(rows, schema=PREPROCESSED_V1.arrow()),
                  PREPROCESSED_V1, Provenance("", 0, "preprocess", "test"))
    write_manifest(folder)
    with pytest.raises(SchemaError, match=r"values of 12288 bytes expected \(<f4 \[3, 32, 32\]\), found \[12284, 12288\]"):
        PreprocessedDataset(folder, target="image")


def test_training_twice_gives_the_same_model_and_another_seed_another(synthetic_root, outcome):
    task = "cuboid_placement_single"
    common = ["--root", synthetic_root, "--set", "train.epochs=2", "--set", "train.validation_share=0.2",
              "--set", "train.threads=1", "--set", "train.batch_size=32", "--set", "train.device=cpu"]
    checkpoint = synthetic_root / "models" / task / "model.pt"

    def weights(*extra):
        torch.rand(7)  # whatever the global generator did before, the stage seeds it
        assert outcome("run", "train", "--task", task, *common, *extra) == 0
        return torch.load(checkpoint, map_location="cpu", weights_only=True)["state_dict"]

    first, second, other = weights(), weights(), weights("--set", "train.seed=1")
    assert first.keys() == second.keys()
    assert all(torch.equal(first[k], second[k]) for k in first)
    assert not all(torch.equal(first[k], other[k]) for k in first)
