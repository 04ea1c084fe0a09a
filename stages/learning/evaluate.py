"""Stage ``evaluate``: score a trained model; write DVC metrics, a confusion plot and a model card.

Scores the validation split the model was trained beside (the same split rule and seed)
and, when present, the second synthetic test set ``datasets/<task>/preprocessed_robust/``
rendered with other seeds for the camera pose and the sensor noise, a first check of
robustness to viewpoint and noise, and every family of the robustness suite
(``datasets/<task>/suite/preprocessed/<family>/``, :mod:`stages.imaging.suite`): a frame
the family's render flagged (too few valid pixels, ...) has no input and counts as
misjudged. Writes ``models/<task>/metrics.json`` (DVC metrics; the suite under ``shifts``),
``models/<task>/confusion.csv`` (DVC confusion plot), ``models/<task>/shifts.csv`` (DVC plot:
the headline score of every family) and ``models/<task>/MODEL_CARD.md``;
with ``--variant NAME``, the same files of ``models/<task>/variants/<NAME>/`` (or, for an
ensemble of ``train.ensembles``, ``models/<task>/ensembles/<NAME>/``).

Classifiers: top-1 and balanced accuracy, per-mode precision, recall, F1. Segmenters:
presence/absence accuracy (SPEC A7), mean IoU, pixel accuracy and per-class pixel scores.
Both: inference milliseconds per image on one CPU core (batch 1, median of 50 runs).
"""

from __future__ import annotations

import csv
import json
import time
from typing import Any

import numpy as np
import torch

from pipeline.artefacts import read_parquet
from pipeline.atomic import atomic_path
from pipeline.runner import ENRICHED_FIRST_EPISODE
from pipeline.stage import StageContext
from schemas.depth import CLASS_FIRST_MODE, FLAG_OK, SUITE_FRAMES_FILE, SUITE_FRAMES_V1
from stages.depth.shifts import CLEAN
from stages.learning.params import EvaluateParams
from stages.learning.train import scored_model_dir
from stages.models.checkpoint import load_checkpoint
from stages.models.data import PreprocessedDataset
from stages.models.metrics import classification_scores, segmentation_scores
from stages.models.split import validation_mask
from stages.models.trainer import predict_logits

STAGE = "evaluate"


def inference_ms(model, example, runs: int) -> float:
    """Median milliseconds of one single-image forward pass on one CPU thread."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        x = example[None].float()
        times = []
        with torch.inference_mode():
            for i in range(runs + 5):
                started = time.perf_counter()
                model(x)
                if i >= 5:  # the first calls allocate and pick kernels
                    times.append(time.perf_counter() - started)
        return round(float(np.median(times)) * 1e3, 3)
    finally:
        torch.set_num_threads(threads)


def score(model, meta: dict, data, params: EvaluateParams) -> dict:
    pred = predict_logits(model, data.x, 64, "cpu").argmax(1).numpy()
    truth = data.y.numpy()
    if meta["kind"] == "classifier":
        return classification_scores(truth, pred, meta["classes"])
    scores = segmentation_scores(truth, pred, meta["classes"], CLASS_FIRST_MODE, params.presence_min_pixels)
    valid = truth != 255
    scores["pixels"] = classification_scores(truth[valid], pred[valid], meta["classes"])
    return scores


def headline_key(kind: str) -> str:
    """The headline score of a model kind: top-1 for a classifier, presence accuracy for a segmenter."""
    return "top1_accuracy" if kind == "classifier" else "presence_accuracy"


def family_scores(model, meta: dict, folder, params: EvaluateParams) -> dict:
    """The scores of one suite family: the headline counting flagged frames as misjudged, the
    images scored, the flagged frames and every mode's recall (a segmenter's: over pixels)."""
    key = headline_key(meta["kind"])
    flags = read_parquet(folder / SUITE_FRAMES_FILE, SUITE_FRAMES_V1).column("flag").to_pylist()
    flagged = sum(1 for flag in flags if flag != FLAG_OK)
    images, recall, scored = 0, {}, float("nan")
    if any(p.name.startswith("shard-") for p in folder.iterdir()):
        target = "image" if meta["kind"] == "classifier" else "pixels"
        data = PreprocessedDataset(folder, target=target, channels=tuple(meta["input_spec"]["channels"]))
        if len(data.y):
            scores = score(model, meta, data, params)
            images, scored = scores["images"], scores[key]
            per_mode = scores["per_mode"] if meta["kind"] == "classifier" else scores["pixels"]["per_mode"]
            recall = {mode: row["recall"] for mode, row in per_mode.items() if row["support"]}
    counted = images + flagged
    headline = (scored * images / counted) if images else (0.0 if flagged else float("nan"))
    return {key: headline, "images": images, "flagged": flagged, "frames": len(flags),
            f"{key}_of_images": scored, "recall": recall}


def suite_scores(model, meta: dict, suite_dir, shifts: dict, params: EvaluateParams) -> dict:
    """Every family of the suite found in ``suite_dir``: ``clean`` first, then in ``shifts``' order."""
    names = [CLEAN, *shifts]
    folders = {p.name: p for p in suite_dir.iterdir() if p.is_dir() and not p.name.startswith(".")}
    order = [n for n in names if n in folders] + sorted(set(folders) - set(names))
    return {name: family_scores(model, meta, folders[name], params) for name in order}


def _members(members: list[dict]) -> str:
    """``name (model), ...`` of an ensemble's members."""
    return ", ".join(f"{m['name']} ({m['model']})" for m in members)


def _per_mode_lines(kind: str, sets: dict[str, dict | None]) -> list[str]:
    """The card's per-mode table: recall and precision with their 95 % Wilson intervals and counts."""
    unit = "images" if kind == "classifier" else "pixels"
    lines = ["", "## Per mode", "", f"Recall and precision with their 95 % Wilson intervals; counts in {unit}; "
             "balanced accuracy is the mean recall over the modes present.", "",
             f"| set | mode | recall [95 %] | {unit} | precision [95 %] | predicted |", "|---|---|---|---|---|---|"]
    for name, scores in sets.items():
        if not scores:
            continue
        table = scores if kind == "classifier" else scores["pixels"]
        for mode, row in table["per_mode"].items():
            if row["support"] or row["predicted"]:
                r_low, r_high = row["recall_interval"]
                p_low, p_high = row["precision_interval"]
                lines.append(f"| {name} | {mode} | {row['recall']:.3f} [{r_low:.3f}, {r_high:.3f}] | {row['support']} "
                             f"| {row['precision']:.3f} [{p_low:.3f}, {p_high:.3f}] | {row['predicted']} |")
        lines.append(f"| {name} | balanced accuracy | {table['balanced_accuracy']:.3f} | | | |")
    return lines


def _card(task: str, meta: dict, metrics: dict) -> str:
    val, robust = metrics["validation"], metrics.get("robust")
    headline = ("top-1 accuracy", "top1_accuracy") if meta["kind"] == "classifier" else ("presence/absence accuracy", "presence_accuracy")
    variant = f" (variant {meta['variant']})" if meta.get("variant") else ""
    lines = [
        f"# Model card: {meta['model_name']} for {task}{variant}", "",
        f"- kind: {meta['kind']}; classes: {', '.join(meta['classes'])}",
        f"- input: {', '.join(meta['input_spec']['channels'])} at {meta['input_spec']['height']}x{meta['input_spec']['width']} px,"
        f" {meta['input_spec']['normalisation']}",
        f"- data: {', '.join(f'{k} (sha256 {v[:12]})' for k, v in meta['data'].items())}",
        f"- images: {meta['images']['train']} train, {meta['images']['validation']} validation (by episode)",
        f"- params hash: {meta['params_hash']}; code {meta['package_version']} at {meta['git_revision']}",
        (f"- the mean probabilities of {_members(meta['ensemble'])}" if meta.get("ensemble")
         else f"- best epoch {meta['best_epoch']}, training {meta['train_images_per_s']} images/s"),
        "", "## Scores", "",
        f"- validation {headline[0]}: {val[headline[1]]:.4f} ({val['images']} images)",
    ]
    nominal = metrics.get("validation_nominal")
    if nominal:
        lines.append(f"- nominal validation (the extra episodes of enrich left out) {headline[0]}: "
                     f"{nominal[headline[1]]:.4f} ({nominal['images']} images)")
    if robust:
        lines.append(f"- second test set (other camera and noise seeds) {headline[0]}: {robust[headline[1]]:.4f} ({robust['images']} images)")
    lines.append(f"- inference: {metrics['inference_ms_per_image_1_core']} ms per image on one CPU core")
    lines += _per_mode_lines(meta["kind"], {"validation": val, "second test set": robust})
    if metrics.get("shifts"):
        lines += ["", "## Robustness suite", "",
                  f"The validation episodes through each sensor shift (evaluate.shifts); {headline[0]} with flagged "
                  "frames (no valid input) counted as misjudged; recall per mode.", "",
                  f"| family | {headline[0]} | images | flagged | recall per mode |", "|---|---|---|---|---|"]
        for name, row in metrics["shifts"].items():
            recall = ", ".join(f"{m} {r:.2f}" for m, r in row["recall"].items())
            lines.append(f"| {name} | {row[headline[1]]:.4f} | {row['images']} | {row['flagged']} | {recall} |")
    lines += ["", "Synthetic data only: scores on real sensor frames will be lower (the thesis: 60-67 %)."]
    return "\n".join(lines) + "\n"


def run(ctx: StageContext) -> dict[str, Any]:
    out = scored_model_dir(ctx)
    model, meta = load_checkpoint(out / "model.pt")
    target = "image" if meta["kind"] == "classifier" else "pixels"
    channels = tuple(meta["input_spec"]["channels"])
    share, split_seed = meta["params"]["validation_share"], meta["params"]["split_seed"]
    enriched_share = meta["params"].get("enriched_validation_share")
    data = PreprocessedDataset(ctx.paths.preprocessed_dir, target=target, channels=channels,
                               keep_episodes=lambda episodes: validation_mask(episodes, share, split_seed, enriched_share))
    metrics: dict[str, Any] = {"task": ctx.task, "model": meta["model_name"], "kind": meta["kind"],
                               **({"variant": ctx.variant} if ctx.variant else {}),
                               "input_channels": list(channels),
                               "validation": score(model, meta, data, ctx.params.evaluate)}
    if (data.episodes >= ENRICHED_FIRST_EPISODE).any():  # the nominal distribution's own validation images
        nominal = PreprocessedDataset(ctx.paths.preprocessed_dir, target=target, channels=channels, keep_episodes=lambda e: (
            validation_mask(e, share, split_seed) & (np.asarray(e) < ENRICHED_FIRST_EPISODE)))
        metrics["validation_nominal"] = score(model, meta, nominal, ctx.params.evaluate)
    robust_dir = ctx.paths.preprocessed_robust_dir
    if robust_dir.exists():
        robust = PreprocessedDataset(robust_dir, target=target, channels=channels)
        metrics["robust"] = score(model, meta, robust, ctx.params.evaluate)
    suite_dir = ctx.paths.suite_preprocessed_dir
    if suite_dir.is_dir():
        metrics["shifts"] = suite_scores(model, meta, suite_dir, ctx.params.evaluate.shifts, ctx.params.evaluate)
    metrics["inference_ms_per_image_1_core"] = inference_ms(model, data.x[0], ctx.params.evaluate.timing_runs)
    metrics["train_images_per_s"] = meta["train_images_per_s"]
    with atomic_path(out / "metrics.json") as tmp:
        tmp.write_text(json.dumps(metrics, indent=2))
    confusion = metrics["validation"]["confusion"] if meta["kind"] == "classifier" else metrics["validation"]["pixels"]["confusion"]
    with atomic_path(out / "confusion.csv") as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["actual", "predicted", "count"])
        for i, row in enumerate(confusion):
            for j, n in enumerate(row):
                writer.writerow([meta["classes"][i], meta["classes"][j], n])
    key = headline_key(meta["kind"])
    with atomic_path(out / "shifts.csv") as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["family", "score", "images", "flagged"])  # score: the headline (top-1 or presence)
        for name, row in metrics.get("shifts", {}).items():
            writer.writerow([name, round(row[key], 4), row["images"], row["flagged"]])
    with atomic_path(out / "MODEL_CARD.md") as tmp:
        tmp.write_text(_card(ctx.task, meta, metrics))
    summary = {"model": meta["model_name"], f"validation {key}": round(metrics["validation"][key], 4)}
    if "robust" in metrics:
        summary[f"second test set {key}"] = round(metrics["robust"][key], 4)
    if "shifts" in metrics:
        worst = min(metrics["shifts"].items(), key=lambda item: item[1][key])
        summary[f"suite {key}, worst family"] = f"{worst[1][key]:.4f} ({worst[0]})"
    if meta["kind"] == "segmenter":
        summary["validation mean IoU"] = round(metrics["validation"]["mean_iou"], 4)
    summary["inference ms/image, 1 core"] = metrics["inference_ms_per_image_1_core"]
    summary["written to"] = str(out / "metrics.json")
    return summary

