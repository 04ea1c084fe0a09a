"""``outcome predict MODEL IMAGE``: the mode of a depth image and its corrective action.

The image goes through the preprocessing the model was trained on, read from the
checkpoint: ground-plane removal (when the task's training data had it), heights above
the fitted ground plane as a B-bit bitmap, the crop, the resize and the Sobel channels.
A real camera's pose is not known, so the tabletop frame comes from the RANSAC plane fit
itself (height = signed distance from the dominant plane), as ``preprocess.heights: plane``
trains the models. The crop is ``--crop U,V,W,H`` in image pixels (for example around the
container), else the centred square of the frame. A model that reads the ``change``
channel (the YCB tasks' own models) also needs ``--before IMAGE``: the same view just
before the placement, preprocessed alike, with a plane fitted on it too where the model
was trained so, and aligned to the image after where its training did
(``preprocess.register_before: ecc``). One that reads ``container_distance`` needs
``--container FILE``: the container's pose in the camera frame and its inner size
(:func:`load_container`), a pose estimate as a robot has it.

Images: a 16-bit PNG with ``--scale`` metres per unit (default 0.001, millimetres; TUM
frames use 0.0002), 0 = no depth; or a ``.npy`` array of metres (H x W or H x W x 1), NaN =
no depth; at least the model's input size on each side. Corrective actions come from the
labels of the project the model was trained in (recorded in the checkpoint; else
``--root``'s) unless ``--labels`` names a file; a mode without one is named in a warning.
Where the label names a primitive and that project has measured it
(``datasets/<task>/actions/summary.json``), its success rate on the mode is printed too.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from rich.table import Table
from rich.text import Text

from cli.action_labels import by_mode, figures_of, rate_line
from pipeline.errors import InputError
from pipeline.paths import TaskPaths
from stages.depth.bitmap import BitmapParams, Crop, cut, intensity_from_mm, plane_reference, resize
from stages.depth.camera import Intrinsics
from stages.depth.container_frame import (
    CONTAINER_DISTANCE,
    ContainerBox,
    bitmap_channels,
    container_distance,
    with_container_distance,
)
from stages.depth.kinect import to_millimetres_u16
from stages.depth.planes import MIN_PLANE_PIXELS, PlaneRemovalParams, fit_plane, plane_distance
from stages.depth.registration import align_before
from stages.depth.sobel import NEEDS_BEFORE, network_channels
from stages.models.checkpoint import load_checkpoint
from stages.modes.action_summary import read_summary
from stages.modes.labels import read_label_entries


def load_depth(path: Path, scale: float) -> np.ndarray:
    """Depth in metres (float32, NaN = none) from a 16-bit PNG or a ``.npy`` array."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.suffix.lower() == ".npy":
        try:
            depth = np.load(path, allow_pickle=False)
        except ValueError as error:
            raise InputError(f"{path}: not a readable .npy array ({error})") from None
        if depth.ndim == 3 and depth.shape[2] == 1:
            depth = depth[:, :, 0]
        if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
            raise InputError(f"{path}: expected an H x W (or H x W x 1) float array of metres, found {depth.dtype} "
                             f"{depth.shape}")
        depth = depth.astype(np.float32)
        depth[~(depth > 0)] = np.nan
    else:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise InputError(f"{path}: not an image (expected a 16-bit PNG of depth or a .npy of metres)")
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[:, :, 0]
        if image.ndim != 2 or image.dtype != np.uint16:
            raise InputError(f"{path}: expected a single-channel 16-bit depth image, found {image.dtype} {image.shape}")
        depth = image.astype(np.float32) * np.float32(scale)
        depth[image == 0] = np.nan
    if not np.isfinite(depth).any():
        raise InputError(f"{path}: the image holds no valid depth (all zero or NaN)")
    return depth


def check_size(depth_m: np.ndarray, meta: dict[str, Any], name: str) -> None:
    """An image smaller than the model's input on a side cannot be cropped and resized to it."""
    spec = meta["input_spec"]
    height, width = depth_m.shape
    if height < spec["height"] or width < spec["width"]:
        raise InputError(f"{name}: the image is {width}x{height} px; this model reads {spec['width']}x{spec['height']} "
                         "px crops, so the image needs at least that size")


def parse_crop(text: str | None, shape: tuple[int, int], aspect: float) -> Crop:
    """``U,V,W,H`` pixels, or the centred crop of the output's aspect (width / height)."""
    if text:
        try:
            u, v, w, h = (int(p) for p in text.split(","))
        except ValueError:
            raise InputError(f"--crop {text!r}: expected U,V,WIDTH,HEIGHT in pixels") from None
        if w <= 0 or h <= 0:
            raise InputError(f"--crop {text!r}: width and height must be positive")
        return Crop(u, v, w, h)
    height, width = shape
    h = min(height, int(width / aspect))
    w = int(h * aspect)
    return Crop((width - w) // 2, (height - h) // 2, w, h)


def model_input(depth_m: np.ndarray, intrinsics: Intrinsics, meta: dict[str, Any], crop_text: str | None,
                before_m: np.ndarray | None = None,
                container: tuple[np.ndarray, ContainerBox] | None = None) -> np.ndarray:
    """The (channels, H, W) float32 input the checkpoint's model expects (``before_m``: the
    depth before the placement, metres, for the ``change`` channel; ``container``: the
    camera -> container transform and the inner box, :func:`load_container`, for the
    ``container_distance`` channel)."""
    channels = tuple(meta["input_spec"]["channels"])
    if CONTAINER_DISTANCE in channels and container is None:
        raise InputError(f"this {meta['task']} model reads the {CONTAINER_DISTANCE!r} channel: pass --container FILE, "
                         "the container's pose in the camera frame and its inner size (outcome predict --help)")
    if NEEDS_BEFORE in channels and before_m is None:
        raise InputError(f"this {meta['task']} model reads the {NEEDS_BEFORE!r} channel: pass --before IMAGE, the depth "
                         "image of the same view just before the placement")
    if before_m is not None and before_m.shape != depth_m.shape:
        raise InputError(f"--before: expected an image of the same size as the image, {depth_m.shape[1]}x{depth_m.shape[0]} "
                         f"px, got {before_m.shape[1]}x{before_m.shape[0]}")
    plane_params = PlaneRemovalParams(**meta["plane_removal"])
    plane = fit_plane(depth_m, intrinsics, plane_params.model_copy(update={"enabled": True}))
    camera_to_world = plane_reference(plane)
    bitmap = BitmapParams(**meta["preprocess"]["bitmap"])
    height, width = bitmap.output_px
    crop = parse_crop(crop_text, depth_m.shape, width / height)

    def window_of(depth_in: np.ndarray) -> np.ndarray:
        """The crop of one image in millimetres, the plane fitted on the image after removed where the task's data had it."""
        depth = depth_in.copy()
        if plane_params.enabled:
            depth[np.abs(plane_distance(depth_in, intrinsics, plane)) <= plane_params.distance_threshold_m] = np.nan
        return cut(to_millimetres_u16(depth), crop)

    def bitmap_of(window: np.ndarray, tabletop: np.ndarray = camera_to_world) -> np.ndarray:
        image = intensity_from_mm(window, tabletop, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy,
                                  (crop.u, crop.v), bitmap)
        return resize(image, bitmap)

    window = window_of(depth_m)
    before = None
    if NEEDS_BEFORE in channels:
        preprocess = meta["preprocess"]
        tabletop = camera_to_world
        if preprocess.get("heights", "pose") == "plane" and np.count_nonzero(np.isfinite(before_m)) >= MIN_PLANE_PIXELS:
            # the frame before on a plane of its own: each frame's depth calibration apart
            tabletop = plane_reference(fit_plane(before_m, intrinsics, plane_params.model_copy(update={"enabled": True})))
        before = bitmap_of(window_of(before_m), tabletop)
        if preprocess.get("register_before", "none") == "ecc":
            before = align_before(bitmap_of(window), before)
    inputs = network_channels(bitmap_of(window), bitmap.bit_depth, bitmap_channels(channels), before)
    if CONTAINER_DISTANCE not in channels:
        return inputs
    camera_to_container, box = container
    distance = container_distance(window, camera_to_container, intrinsics.fx, intrinsics.fy, intrinsics.cx,
                                  intrinsics.cy, (crop.u, crop.v), box)
    return with_container_distance(inputs, channels, resize(distance, bitmap))


def load_container(path: Path) -> tuple[np.ndarray, ContainerBox]:
    """``--container FILE``: the container's pose in the camera frame and its inner size.

    The file is JSON: ``{"pose_in_camera": 4x4 rows, "inner_size_m": [L, W, H]}``, the pose
    mapping container-frame points (origin at the centre of the inner floor surface, z up)
    to camera-frame points (OpenCV axes: x right, y down, z forward), metres; L, W, H the
    inner length, width and rim height. Returns the camera -> container transform and the
    box in its own frame.
    """
    try:
        data = json.loads(Path(path).read_text())
        pose = np.asarray(data["pose_in_camera"], dtype=np.float64)
        length, width, height = (float(v) for v in data["inner_size_m"])
    except FileNotFoundError:
        raise InputError(f"--container {path}: no such file") from None
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise InputError(f"--container {path}: expected JSON with 'pose_in_camera' (4x4) and 'inner_size_m' "
                         f"([L, W, H] metres), got an error: {error!r}") from None
    if pose.shape != (4, 4) or not np.allclose(pose[3], [0, 0, 0, 1]) or not np.allclose(
            pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-4):
        raise InputError(f"--container {path}: 'pose_in_camera' must be a 4x4 rigid transform, got {pose.tolist()}")
    if min(length, width, height) <= 0:
        raise InputError(f"--container {path}: 'inner_size_m' must be positive, got {[length, width, height]}")
    return np.linalg.inv(pose), ContainerBox(0.0, 0.0, 0.0, 0.0, length, width, height)


def predict(model_path: Path, image_path: Path, scale: float, intrinsics_text: str | None, crop: str | None,
            labels_path: Path | None, root: Path, before_path: Path | None = None,
            container_path: Path | None = None) -> dict[str, Any]:
    """Mode probabilities and corrective actions for one depth image (and the one before the placement)."""
    model, meta = load_checkpoint(model_path)
    depth = load_depth(image_path, scale)
    check_size(depth, meta, str(image_path))
    given = {} if intrinsics_text is None else _intrinsics(intrinsics_text)
    intrinsics = Intrinsics(**{**meta["intrinsics"], "width": depth.shape[1], "height": depth.shape[0], **given})
    before = None if before_path is None else load_depth(before_path, scale)
    container = None if container_path is None else load_container(container_path)
    x = torch.from_numpy(model_input(depth, intrinsics, meta, crop, before, container))[None]
    with torch.inference_mode():
        probabilities = torch.softmax(model(x), dim=1)[0].numpy()
    labels_path = labels_path or default_labels(meta, root)
    labels = read_label_entries(labels_path)
    classes = meta["classes"]
    modes = classes if meta["kind"] == "classifier" else classes[2:]
    unknown = [m for m in modes if m not in labels]
    if len(unknown) == len(modes) and labels:
        raise InputError(f"{labels_path}: none of the model's modes ({', '.join(modes)}) has a label; "
                         f"are these the labels of another task? (the model is for {meta['task']})")
    if meta["kind"] == "classifier":
        scores = {c: float(p) for c, p in zip(classes, probabilities)}
    else:  # a segmenter: each mode's share of the pixels labelled as some mode
        labels_map = probabilities.argmax(0)
        counts = np.array([(labels_map == i).sum() for i in range(len(classes))], dtype=float)[2:]
        scores = {c: float(n / counts.sum()) if counts.sum() else 0.0 for c, n in zip(modes, counts)}
    best = max(scores, key=scores.get)
    label = labels.get(best)
    return {"model": str(model_path), "task": meta["task"], "kind": meta["kind"], "image": str(image_path),
            "probabilities": scores, "mode": best, "action": label.action if label else None,
            "primitive": label.primitive if label else None, "labels": str(labels_path), "unlabelled": unknown,
            **measured_action(meta, root, best, label.primitive if label else None)}


def measured_action(meta: dict[str, Any], root: Path, mode: str, primitive: str | None) -> dict[str, Any]:
    """``measured``: the figures of ``primitive`` on ``mode`` (P(success), 95 % interval, cost, trials)
    from the actions summary of the model's project (:func:`default_summary`), or None where
    there is none, the label names no primitive or it was not tried there; ``measured_best``:
    the mode's best primitive's figures (or None); ``actions_summary``: the file read (or None)."""
    path = default_summary(meta, root)
    if path is None:
        return {"measured": None, "measured_best": None, "actions_summary": None}
    entry = by_mode(read_summary(path)).get(mode)
    return {"measured": figures_of(entry, primitive), "measured_best": figures_of(entry, entry["best"] if entry else None),
            "actions_summary": str(path)}


def default_summary(meta: dict[str, Any], root: Path) -> Path | None:
    """``datasets/<task>/actions/summary.json`` of the project the model was trained in (the
    checkpoint's ``project``), else under ``root``; None where neither has one."""
    for project in (meta.get("project"), root):
        if project:
            path = TaskPaths(Path(project), meta["task"]).actions_dir / "summary.json"
            if path.exists():
                return path
    return None


def default_labels(meta: dict[str, Any], root: Path) -> Path:
    """The labels file of the model's task in the project it was trained in (the checkpoint's
    ``project``), else under ``root``."""
    recorded = meta.get("project")
    if recorded:
        path = TaskPaths(Path(recorded), meta["task"]).labels
        if path.exists():
            return path
    return TaskPaths(root, meta["task"]).labels


def _intrinsics(text: str) -> dict[str, float]:
    try:
        fx, fy, cx, cy = (float(p) for p in text.split(","))
    except ValueError:
        raise InputError(f"--intrinsics {text!r}: expected FX,FY,CX,CY in pixels") from None
    return {"fx": fx, "fy": fy, "cx": cx, "cy": cy}


def print_prediction(result: dict[str, Any], as_json: bool, console) -> None:
    if as_json:
        print(json.dumps(result))
        return
    word = "probability" if result["kind"] == "classifier" else "share of mode pixels"
    # Paths, mode names and labels are printed as they are, never read as rich markup.
    table = Table("mode", word, "corrective action", title=Text(f"{result['image']} ({result['task']}, {result['kind']})"))
    for mode, p in sorted(result["probabilities"].items(), key=lambda kv: -kv[1]):
        table.add_row(Text(mode), f"{p:.3f}", "")
    console.print(table)
    primitive = f" ({result['primitive']})" if result.get("primitive") else ""
    console.print(Text.assemble("most likely: ", (result["mode"], "bold"),
                                f" -> {result['action'] or 'UNLABELLED'}{primitive}"))
    if result.get("measured"):
        console.print(Text(f"measured success of {rate_line(result['measured'])} on {result['mode']} "
                           f"({result['actions_summary']})"), soft_wrap=True)
    elif result.get("primitive") and result.get("actions_summary"):
        console.print(Text(f"{result['primitive']} was not tried on {result['mode']} ({result['actions_summary']})"),
                      soft_wrap=True)
    best = result.get("measured_best")
    if best and best["primitive"] != result.get("primitive"):
        console.print(Text(f"measured best on {result['mode']}: {rate_line(best)}"), soft_wrap=True)


def warn_unlabelled(result: dict[str, Any], console) -> None:
    """A warning naming the model's modes that have no corrective action in the labels used."""
    if result["unlabelled"]:
        console.print(Text.assemble(("warning:", "yellow"), f" {len(result['unlabelled'])} mode(s) without a corrective "
                                    f"action in {result['labels']}: {', '.join(result['unlabelled'])} "
                                    f"(outcome label {result['task']} MODE ACTION)"))
