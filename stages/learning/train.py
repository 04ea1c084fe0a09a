"""Stage ``train``: fit the task's outcome model on its preprocessed images.

Inputs: ``datasets/<task>/preprocessed/`` (network inputs and targets, schema
``depth.preprocessed``). Outputs: ``models/<task>/model.pt`` (a checkpoint loadable with
``torch.load(..., weights_only=True)``) and ``models/<task>/history.csv`` (a DVC plot).
The model is the task's ``tasks.<task>.train.model`` from the registry (``outcome list``); a classifier
learns the judged object's mode, a segmenter the per-pixel class map. The split is 95 % /
5 % by episode, stable as the dataset grows (:mod:`stages.models.split`).

A *model variant* (``train.variants``) is another model of a task, trained on the same
images and split and scored the same way, with its own architecture, input channels or
builder arguments: ``--variant NAME`` writes it to ``models/<task>/variants/<NAME>/``.

``tasks.<task>.train.aux_features`` names outcome features (``datasets/<task>/features.parquet``)
that the task's classifiers also regress while training, a multi-task signal of how far an
image lies from a mode's border (:mod:`stages.models.auxiliary`).

Recipes: ``outcome run train --task cuboid_placement_single --set train.epochs=5``;
``outcome run train --task stacking --variant stacking_raw_depth``.
"""

from __future__ import annotations

import csv
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline.artefacts import read_parquet
from pipeline.atomic import atomic_path
from pipeline.errors import ConfigError, StageError
from pipeline.params import params_hash
from pipeline.provenance import file_digest
from pipeline.stage import StageContext
from stages.learning.params import TrainParams
from stages.models.auxiliary import AuxiliaryTargets, auxiliary_targets
from stages.models.checkpoint import save_checkpoint
from stages.models.data import PreprocessedDataset
from stages.models.split import validation_mask
from stages.models.trainer import TrainConfig, fit, native_bf16
from stages.models.zoo import MODELS, InputSpec, create_model
from stages.tasks import TASKS

STAGE = "train"


def resolve_device(name: str) -> str:
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("train.device = 'cuda' but no CUDA device is available; use 'auto' or 'cpu'")
    return "cuda" if name == "auto" and torch.cuda.is_available() else ("cpu" if name == "auto" else name)


def resolve_compile(setting: bool | str, model: str, device: str) -> bool:
    """Whether ``model``'s training steps go through ``torch.compile`` (``train.compile``).

    Raises:
        ConfigError: ``train.compile = true`` on a CPU without a C++ compiler, which
            torch's CPU code generator needs.
    """
    has_compiler = any(shutil.which(c) for c in (os.environ.get("CXX", "g++"), "g++", "clang++"))
    if setting == "auto":
        return MODELS.get(model).compiles and device == "cpu" and has_compiler
    if setting and device == "cpu" and not has_compiler:
        raise ConfigError("train.compile = true: torch.compile on a CPU needs a C++ compiler (g++ or clang++, or $CXX); "
                          "none is on PATH. Install one (apt-get install g++) or set train.compile=auto")
    return bool(setting)


def resolve_channels_last(setting: bool | str, model: str, precision: str, device: str) -> bool:
    """Whether ``model`` trains with weights and batches in NHWC memory layout (``train.channels_last``).

    ``auto``: the models registered so (``unet_small``: oneDNN's NHWC kernels train its
    thin layers faster), in fp32 on a CPU; not under bf16 autocast, where it ran slower so,
    nor on CUDA, which was not measured. Compiled ``cnn_small`` gained too little so to
    change the weights of its defaults for (docs/performance.md, "Measured choices"). ``resnet_slim`` is NHWC
    whatever this says (:mod:`stages.models.resnet`).
    """
    if setting == "auto":
        return MODELS.get(model).channels_last and precision == "fp32" and device == "cpu"
    return bool(setting)


def trainable(name: str, key: str) -> str:
    """``name`` if it is a registered model that trains; an assembled one (an ensemble) is a ConfigError."""
    if MODELS.get(name).assembled:
        raise ConfigError(f"{key} = {name!r}: that model is assembled from trained models by the ensemble stage "
                          "(train.ensembles), it cannot be trained")
    return name


@dataclass(frozen=True)
class ModelRun:
    """What one train/evaluate run is about: the model, its inputs and where it lives."""

    model: str
    channels: tuple[str, ...]
    model_kwargs: dict[str, Any]
    out_dir: Path
    variant: str | None = None
    epochs: int | None = None  # None: train.epochs
    seed: int | None = None  # None: train.seed


def model_run(ctx: StageContext) -> ModelRun:
    """The task's own model (``tasks.<task>.train``), or the variant ``ctx.variant`` of it
    (the CLI has checked that the variant is the task's)."""
    own = ctx.task_params.train
    if ctx.variant is None:
        model = trainable(own.model, f"tasks.{ctx.task}.train.model")
        channels = own.channels_or(ctx.params.train.channels)
        return ModelRun(model, channels, own.model_kwargs, ctx.paths.models_dir, epochs=own.epochs)
    variant = ctx.params.train.variants[ctx.variant]
    trainable(variant.model, f"train.variants.{ctx.variant}.model")  # an unknown name fails here, naming the registered ones
    return ModelRun(variant.model, tuple(variant.channels), variant.model_kwargs, ctx.paths.variant_dir(ctx.variant),
                    ctx.variant, variant.epochs or own.epochs, variant.seed)


def scored_model_dir(ctx: StageContext) -> Path:
    """The folder of the model that ``--variant`` names for evaluate: the task's own model, a
    variant's or an ensemble's (``train.ensembles``)."""
    if ctx.variant is None:
        return ctx.paths.models_dir
    return ctx.paths.ensemble_dir(ctx.variant) if ctx.ensemble else ctx.paths.variant_dir(ctx.variant)


def auxiliary_of(ctx: StageContext, data: PreprocessedDataset, train: np.ndarray) -> AuxiliaryTargets | None:
    """The auxiliary targets of the task's images (``tasks.<task>.train.aux_features``), or None without any."""
    names = tuple(ctx.task_params.train.aux_features)
    if not names or ctx.params.train.aux_weight == 0:
        return None
    path = ctx.paths.features
    if not path.exists():
        raise StageError(f"{path}: missing; tasks.{ctx.task}.train.aux_features needs the features stage's table")
    table = read_parquet(path, TASKS.get(ctx.task).features_schema)
    return auxiliary_targets(table, data.episodes, names, train, str(path.relative_to(ctx.root)))


def run(ctx: StageContext) -> dict[str, Any]:
    params: TrainParams = ctx.params.train
    own = ctx.task_params.train
    preprocess, images = ctx.params.preprocess, ctx.task_params.preprocess
    spec_of_run = model_run(ctx)
    name = spec_of_run.model
    kind = MODELS.get(name).kind
    device = resolve_device(params.device)
    torch.set_num_threads(params.threads or os.cpu_count() or 1)
    folder = ctx.paths.preprocessed_dir
    data = PreprocessedDataset(folder, target="image" if kind == "classifier" else "pixels", channels=spec_of_run.channels)
    if len(data) < 2:
        raise StageError(f"{folder}: {len(data)} usable images; a {kind} needs at least two")
    enriched_share = ctx.params.enrich.validation_share
    val = torch.from_numpy(validation_mask(data.episodes, params.validation_share, params.split_seed, enriched_share))
    if val.all() or not val.any():
        raise StageError(f"{folder}: the {params.validation_share:.0%} split leaves one side empty ({len(data)} images)")
    spec = InputSpec(channels=data.channels, height=data.x.shape[-2], width=data.x.shape[-1])
    kwargs = spec_of_run.model_kwargs
    # The initial weights come from torch's global generator, which this torch seeds anew in
    # every process: seeded here, a rerun gives the same model and train.seed picks another.
    seed = params.seed if spec_of_run.seed is None else spec_of_run.seed
    torch.manual_seed(seed)
    model = create_model(name, num_classes=len(data.classes), input_spec=spec, **kwargs)
    precision = params.precision if params.precision != "auto" else ("bf16" if native_bf16(device) else "fp32")
    config = TrainConfig(spec_of_run.epochs or params.epochs, params.batch_size, params.learning_rate, params.weight_decay, params.patience,
                         seed, device, params.class_weighting, params.flip_augment, precision, params.aux_weight,
                         resolve_compile(params.compile, name, device), params.bn_recalibration_images,
                         channels_last=resolve_channels_last(params.channels_last, name, precision, device))
    aux = auxiliary_of(ctx, data, ~val.numpy()) if kind == "classifier" else None
    result = fit(model, (data.x[~val], data.y[~val]), (data.x[val], data.y[val]), config, ctx.console,
                 aux_train=None if aux is None else aux.values[~val])
    out = spec_of_run.out_dir
    out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(
        out / "model.pt", model.cpu(), data.classes, kwargs,
        params={**params.model_dump(mode="json"), "enriched_validation_share": enriched_share}, task_train=own.model_dump(mode="json"),
        params_hash=params_hash(params, own), task=ctx.task, variant=spec_of_run.variant,
        data={str(folder.relative_to(ctx.root)): file_digest(folder)},
        history=result.history, best_epoch=result.best_epoch, train_images_per_s=round(result.images_per_s, 1),
        precision=precision, seed=seed, compiled=config.compile, channels_last=config.channels_last,
        images={"train": int((~val).sum()), "validation": int(val.sum())},
        # what outcome predict needs to turn a raw depth image into this model's input
        preprocess={**preprocess.model_dump(mode="json"),  # with this task's own channels, bitmap and crop
                    "channels": list(images.channels_or(preprocess.channels)),
                    "bitmap": images.bitmap_within(preprocess.bitmap, ctx.task).model_dump(mode="json")},
        plane_removal=ctx.task_params.render.plane_removal_within(ctx.params.render.plane_removal).model_dump(mode="json"),
        auxiliary=None if aux is None else {"features": list(aux.names), "mean": list(aux.mean), "scale": list(aux.scale)},
        intrinsics=ctx.params.render.intrinsics.model_dump(mode="json"),
        project=str(ctx.root),  # where outcome predict finds the task's labels by default
    )
    with atomic_path(out / "history.csv") as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(result.history[0]))
        writer.writeheader()
        writer.writerows(result.history)
    last = result.history[result.best_epoch - 1]
    return {
        "model": f"{name} ({kind})", "classes": ", ".join(data.classes), "device": f"{device}, {precision}" + (", compiled" if config.compile else "")
                  + (", NHWC" if config.channels_last else ""),
        "images": f"{int((~val).sum())} train, {int(val.sum())} validation",
        "best epoch": f"{result.best_epoch} of {len(result.history)}",
        "auxiliary targets": ", ".join(aux.names) if aux is not None else "none",
        "validation loss": last["val_loss"], "validation accuracy": last["val_accuracy"],
        "training images/s": round(result.images_per_s, 1), "written to": str(out / "model.pt"),
    }

