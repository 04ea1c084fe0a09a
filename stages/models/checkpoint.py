"""Checkpoints that carry everything needed to use them, and load with ``weights_only=True``.

A checkpoint bundles the model name and kwargs, the input spec, the class names, the
resolved params of the training stage, the versions (digests) of the data it saw, the
package version and git revision, and the weights. Only plain containers, numbers,
strings and tensors are stored, so ``torch.load(path, weights_only=True)`` reads it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import nn

from pipeline.atomic import atomic_path
from pipeline.errors import InputError
from pipeline.provenance import git_revision, package_version
from schemas.depth import PREPROCESSED_V1
from stages.models.zoo import InputSpec, create_model

FORMAT = "outcome-factory.checkpoint"
VERSION = 1


def save_checkpoint(path: Path, model: nn.Module, classes: list[str], model_kwargs: dict, **extra: Any) -> Path:
    payload = {
        "format": FORMAT, "version": VERSION, "model_name": model.model_name, "kind": model.kind,
        "model_kwargs": model_kwargs, "input_spec": model.input_spec.as_dict(), "classes": list(classes),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "package_version": package_version(), "git_revision": git_revision(), **extra,
    }
    with atomic_path(Path(path)) as tmp:
        torch.save(payload, tmp)
    return Path(path)


def load_checkpoint(path: Path) -> tuple[nn.Module, dict[str, Any]]:
    """The model (eval mode, CPU) and the checkpoint's metadata; refuses another format or input spec."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such checkpoint")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # noqa: BLE001 - any unreadable file gets the same clear message
        raise InputError(f"{path}: not a readable outcome-factory checkpoint ({type(error).__name__}: {error})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT or payload.get("version") != VERSION:
        raise InputError(f"{path}: not an outcome-factory checkpoint of version {VERSION}")
    spec = InputSpec.from_dict(payload["input_spec"])
    if spec.preprocessing_version != PREPROCESSED_V1.version:
        raise InputError(
            f"{path}: the model was trained on preprocessing version {spec.preprocessing_version}, this code "
            f"makes version {PREPROCESSED_V1.version}; retrain it (dvc repro) rather than predict with mismatched inputs"
        )
    model = create_model(payload["model_name"], num_classes=len(payload["classes"]), input_spec=spec, **payload["model_kwargs"])
    model.load_state_dict(payload["state_dict"])
    model.eval()
    return model, {k: v for k, v in payload.items() if k != "state_dict"}
