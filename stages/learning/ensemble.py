"""Stage ``ensemble``: average the class probabilities of a task's trained classifiers.

Inputs: the checkpoints of the members of ``train.ensembles.<NAME>``, each the task's own
model (named by the task) or one of its variants (``models/<task>/model.pt``,
``models/<task>/variants/<variant>/model.pt``). Output:
``models/<task>/ensembles/<NAME>/model.pt``, one checkpoint of the registered ``ensemble``
model (:mod:`stages.models.ensemble`) that holds the members' weights. Nothing is trained:
the members must share the classes, the preprocessed images (by digest), the bitmap and
crop, the image size and the validation split, which the stage checks. ``evaluate --variant NAME`` scores it and ``outcome predict``
uses it like any other model.

Independent models err on different images, so their mean is often right where one of
them is wrong. Recipe::

    outcome run ensemble --task stacking --variant stacking_ensemble
    outcome run evaluate --task stacking --variant stacking_ensemble
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipeline.errors import StageError
from pipeline.stage import StageContext
from stages.models.checkpoint import load_checkpoint, save_checkpoint
from stages.models.zoo import InputSpec, create_model

STAGE = "ensemble"
# Checkpoint entries that every member must agree on, and what disagreeing would break.
SHARED = {
    "classes": "the classes",
    "data": "the preprocessed images (their digest)",
    "plane_removal": "the ground-plane removal",
    "intrinsics": "the camera intrinsics",
}
SPLIT = ("validation_share", "split_seed")


def member_dir(ctx: StageContext, member: str) -> Path:
    """The folder of a member: the task's own model when it is named by the task, else a variant's."""
    return ctx.paths.models_dir if member == ctx.task else ctx.paths.variant_dir(member)


def _check_agreement(names: list[str], metas: list[dict[str, Any]]) -> None:
    for name, meta in zip(names, metas):  # the kind first: a segmenter differs in everything else too
        if meta["kind"] != "classifier":
            raise StageError(f"ensemble member {name!r} is a {meta['kind']}; an ensemble averages classifiers")
    first, meta0 = names[0], metas[0]
    for name, meta in zip(names[1:], metas[1:]):
        for key, what in SHARED.items():
            if meta.get(key) != meta0.get(key):
                raise StageError(f"ensemble members {first!r} and {name!r} differ in {what} ({key}); retrain them "
                                 "from the same preprocessed images")
        if meta["preprocess"]["bitmap"] != meta0["preprocess"]["bitmap"]:  # what outcome predict rebuilds
            raise StageError(f"ensemble members {first!r} and {name!r} differ in the bitmap and crop (preprocess.bitmap)")
        size = [(m["input_spec"]["height"], m["input_spec"]["width"]) for m in (meta0, meta)]
        if size[0] != size[1]:
            raise StageError(f"ensemble members {first!r} and {name!r} read images of {size[0]} and {size[1]} px")
        for key in SPLIT:
            if meta["params"][key] != meta0["params"][key]:
                raise StageError(f"ensemble members {first!r} and {name!r} were trained on other splits "
                                 f"(train.{key}: {meta0['params'][key]} and {meta['params'][key]})")


def run(ctx: StageContext) -> dict[str, Any]:
    ensemble = ctx.params.train.ensembles[ctx.variant]  # the CLI has checked it is an ensemble of this task
    names = list(ensemble.members)
    loaded = []
    for name in names:
        path = member_dir(ctx, name) / "model.pt"
        if not path.exists():
            raise StageError(f"{path}: missing; train the ensemble member {name!r} first (dvc repro, or outcome run train)")
        loaded.append(load_checkpoint(path))
    metas = [meta for _, meta in loaded]
    _check_agreement(names, metas)
    channels: list[str] = []
    for meta in metas:  # the union of the members' channels, in the order they first appear
        channels += [c for c in meta["input_spec"]["channels"] if c not in channels]
    first = metas[0]
    spec = InputSpec(channels=tuple(channels), height=first["input_spec"]["height"], width=first["input_spec"]["width"])
    members = [{"model": meta["model_name"], "channels": list(meta["input_spec"]["channels"]), "kwargs": meta["model_kwargs"]}
               for meta in metas]
    model = create_model("ensemble", num_classes=len(first["classes"]), input_spec=spec, members=members)
    for module, (member, _) in zip(model.members, loaded):
        module.load_state_dict(member.state_dict())
    out = ctx.paths.ensemble_dir(ctx.variant)
    out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(
        out / "model.pt", model, first["classes"], {"members": members},
        params=first["params"], params_hash=first["params_hash"], task=ctx.task, variant=ctx.variant,
        data=first["data"], history=[], best_epoch=0, train_images_per_s=0.0, precision=first.get("precision"),
        images=first["images"], preprocess=first["preprocess"], plane_removal=first["plane_removal"],
        auxiliary=None, intrinsics=first["intrinsics"], project=str(ctx.root),
        ensemble=[{"name": name, "model": meta["model_name"], "git_revision": meta["git_revision"]}
                  for name, meta in zip(names, metas)],
    )
    return {"members": ", ".join(f"{n} ({m['model_name']})" for n, m in zip(names, metas)),
            "input channels": ", ".join(channels), "classes": ", ".join(first["classes"]),
            "written to": str(out / "model.pt")}

