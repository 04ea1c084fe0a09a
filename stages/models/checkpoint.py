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
from pipeline.errors import FactoryError, InputError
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
    """The model (eval mode, CPU) and the checkpoint's metadata; refuses another format or input spec.

    Raises:
        InputError: Naming the file and the problem: an unreadable file, another format, a
            missing key (``input_spec`` ...), an input spec of another preprocessing version, or
            weights that do not fit the model (the first mismatching parameter with both shapes).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such checkpoint")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # noqa: BLE001 - any unreadable file gets the same clear message
        raise InputError(f"{path}: not a readable outcome-factory checkpoint ({type(error).__name__}: {error})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT or payload.get("version") != VERSION:
        raise InputError(f"{path}: not an outcome-factory checkpoint of version {VERSION}")
    missing = [k for k in REQUIRED if k not in payload]
    if missing:
        raise InputError(f"{path}: the checkpoint lacks {', '.join(map(repr, missing))}; "
                         "retrain it (dvc repro, or outcome run train)")
    spec = _input_spec(path, payload["input_spec"])
    if spec.preprocessing_version != PREPROCESSED_V1.version:
        raise InputError(
            f"{path}: the model was trained on preprocessing version {spec.preprocessing_version}, this code "
            f"makes version {PREPROCESSED_V1.version}; retrain it (dvc repro) rather than predict with mismatched inputs"
        )
    if not isinstance(payload["classes"], list) or not isinstance(payload["model_kwargs"], dict):
        raise InputError(f"{path}: 'classes' must be a list and 'model_kwargs' a mapping")
    try:
        model = create_model(payload["model_name"], num_classes=len(payload["classes"]), input_spec=spec,
                             **payload["model_kwargs"])
    except FactoryError as error:
        raise InputError(f"{path}: {error}") from None
    except (TypeError, ValueError) as error:
        raise InputError(f"{path}: cannot build model {payload['model_name']!r} with the checkpoint's "
                         f"model_kwargs {payload['model_kwargs']!r} ({error})") from None
    _check_weights(path, model, payload["state_dict"])
    model.load_state_dict(payload["state_dict"])
    model.eval()
    return model, {k: v for k, v in payload.items() if k != "state_dict"}


REQUIRED = ("model_name", "kind", "model_kwargs", "input_spec", "classes", "state_dict")


def _input_spec(path: Path, data: Any) -> InputSpec:
    """The checkpoint's input spec; an :class:`InputError` naming the file and the field at fault."""
    fields = InputSpec.__dataclass_fields__
    if not isinstance(data, dict):
        raise InputError(f"{path}: 'input_spec' is {type(data).__name__}, expected a mapping of {', '.join(fields)}")
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise InputError(f"{path}: 'input_spec' has unknown field(s) {', '.join(unknown)}; expected {', '.join(fields)}")
    if "channels" in data and not (isinstance(data["channels"], (list, tuple))
                                   and all(isinstance(c, str) for c in data["channels"])):
        raise InputError(f"{path}: 'input_spec' channels {data['channels']!r}: expected a list of channel names")
    spec = InputSpec.from_dict({"channels": InputSpec.channels, **data})
    for name, least in (("height", 1), ("width", 1), ("preprocessing_version", 0)):
        value = getattr(spec, name)
        if not isinstance(value, int) or isinstance(value, bool) or value < least:
            raise InputError(f"{path}: 'input_spec' {name} {value!r}: expected an integer of at least {least}")
    return spec


def _check_weights(path: Path, model: nn.Module, state: Any) -> None:
    """An :class:`InputError` naming the first missing, unexpected or mis-shaped parameter."""
    if not isinstance(state, dict):
        raise InputError(f"{path}: 'state_dict' is {type(state).__name__}, expected a mapping of parameter tensors")
    expected = model.state_dict()
    for name, tensor in expected.items():
        if name not in state:
            raise InputError(f"{path}: the weights lack parameter {name!r} of model {model.model_name!r} "
                             f"({len([n for n in expected if n not in state])} missing in all)")
        found = state[name]
        if not isinstance(found, torch.Tensor):
            raise InputError(f"{path}: parameter {name!r} is {type(found).__name__}, expected a tensor")
        if found.shape != tensor.shape:
            raise InputError(f"{path}: parameter {name!r} has shape {tuple(found.shape)} in the checkpoint, but "
                             f"model {model.model_name!r} built from its input_spec, classes and model_kwargs "
                             f"expects {tuple(tensor.shape)}")
    extra = [n for n in state if n not in expected]
    if extra:
        raise InputError(f"{path}: the weights hold parameter {extra[0]!r}, which model {model.model_name!r} "
                         f"does not have ({len(extra)} unexpected in all)")
