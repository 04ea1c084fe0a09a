"""The frame before the release: the YCB tasks' second depth image and the ``change`` channel.

A robot's camera sees the settled clutter or stack before the placement; ``render`` draws
that scene too (the released object not yet there) and ``preprocess`` turns the pair into
the ``change`` channel, which ``outcome predict --before`` rebuilds from two real images;
and the ``container_distance`` channel, which ``outcome predict --container`` rebuilds from
the container's pose in the camera frame.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from cli.main import main
from cli.predict import load_container, model_input
from pipeline.errors import ConfigError, InputError
from pipeline.stage import StageContext
from schemas.depth import FLAG_OK, MASK_CONTAINER, MASK_FIRST_OBJECT, MASK_GROUND
from stages.catalogue import load_project_params
from stages.depth.container_frame import ContainerBox, container_distance
from stages.imaging.preprocess import preprocess_from
from stages.imaging.preprocess import run as preprocess
from stages.models.data import PreprocessedDataset
from stages.tasks.physics import HIDDEN_POSITION_M, rows_before_release
from tests.conftest import write_params

pytestmark = pytest.mark.sim
EPISODES = 8
RELEASED = {"clutter_placement": 0, "stacking": -1}  # the released object's index in an episode


def run(root: Path, stage: str, task: str, *args: str) -> int:
    return main(["run", stage, "--task", task, "--root", str(root), "--workers", "0", *args])


@pytest.fixture(scope="module")
def ycb_root(tmp_path_factory) -> Path:
    """Both YCB tasks simulated, rendered through the Kinect model as set (no randomisation:
    the two frames of a view differ only by what the placement changed and the sensor's noise)
    and preprocessed (8 episodes each)."""
    root = tmp_path_factory.mktemp("ycb")
    write_params(root)
    for task in RELEASED:
        sizes = ["--set", f"tasks.{task}.episodes={EPISODES}"]
        assert run(root, "simulate", task, *sizes) == 0 and run(root, "features", task) == 0
        assert run(root, "render", task, "--set", "render.randomise.enabled=false") == 0
        assert run(root, "preprocess", task) == 0
    return root


def frames(root: Path, task: str) -> list[dict]:
    return pq.read_table(sorted((root / "datasets" / task / "depth").glob("frames-*.parquet"))[0]).to_pylist()


@pytest.mark.parametrize("task", list(RELEASED))
def test_the_frame_before_lacks_only_what_the_placement_changed(ycb_root, task):
    checked = 0
    for frame in frames(ycb_root, task):
        if frame["flag"] != FLAG_OK:
            continue
        shape = (frame["height"], frame["width"])
        after = np.frombuffer(frame["depth_mm"], "<u2").reshape(shape).astype(float)
        before = np.frombuffer(frame["before_depth_mm"], "<u2").reshape(shape).astype(float)
        mask = np.frombuffer(frame["mask"], "u1").reshape(shape)
        released = MASK_FIRST_OBJECT + RELEASED[task] % frame["n_objects"]
        on_it = (mask == released) & (after > 0) & (before > 0)
        if on_it.sum() < 50:
            continue  # hidden behind the container or others from this view
        # Where the released object is now, the camera saw something farther away before.
        assert np.median(before[on_it] - after[on_it]) > 10.0  # mm
        # The ground is the same surface in both frames: only the sensor noise differs, within
        # about one disparity step (z^2 / (f b) / 8: 1/8 px at 580 px and a 7.5 cm baseline).
        ground = (mask == 1) & (after > 0) & (before > 0)
        step_mm = (after[ground] / 1000) ** 2 / (580 * 0.075) / 8 * 1000
        assert np.median(np.abs(before[ground] - after[ground]) / step_mm) <= 1.0
        checked += 1
    assert checked >= 3


@pytest.mark.parametrize("task", list(RELEASED))
def test_the_mcap_view_holds_the_frame_before(ycb_root, task):
    """Foxglove shows the pair the change channel is made of: /depth/before_image beside /depth/image."""
    rows = {f["episode"]: f for f in frames(ycb_root, task)}
    path = sorted((ycb_root / "datasets" / task / "depth").glob("frames-*.mcap"))[0]
    seen = {}
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=["/depth/before_image"]):
            episode = message.log_time // 100_000_000
            assert decoded.encoding == "16UC1" and decoded.frame_id == "camera"
            seen[episode] = bytes(decoded.data)
    shown = {e for e, r in rows.items() if np.frombuffer(r["depth_mm"], "<u2").any()}
    assert set(seen) == shown and len(shown) >= 3
    assert all(seen[e] == rows[e]["before_depth_mm"] for e in shown)


def test_cuboid_frames_have_no_frame_before(tmp_path):
    write_params(tmp_path, episodes=2)
    assert run(tmp_path, "simulate", "cuboid_placement") == 0 and run(tmp_path, "render", "cuboid_placement") == 0
    assert all(f["before_depth_mm"] is None for f in frames(tmp_path, "cuboid_placement"))
    params = load_project_params(tmp_path / "params.yaml", ["tasks.cuboid_placement.preprocess.channels=[gx, gy, change]"])
    with pytest.raises(ConfigError, match="'change' needs a frame from before the release, and cuboid_placement renders none"):
        preprocess(StageContext("preprocess", params, tmp_path, "cuboid_placement"))


@pytest.mark.parametrize("task", list(RELEASED))
def test_change_channel_marks_the_released_object(ycb_root, task):
    data = PreprocessedDataset(ycb_root / "datasets" / task / "preprocessed", target="pixels")
    assert "change" in data.channels and data.channels[:3] == ("gx", "gy", "magnitude")
    change = data.x[:, data.channels.index("change")].numpy()
    judged = data.y.numpy()
    on_released = (judged >= 2) & (judged != 255)  # the judged object's pixels carry its mode
    background = judged == 0
    assert change[on_released].mean() > 0.05  # it stands above what was there (0.6 m over 255 levels)
    assert np.abs(np.median(change[background])) < 0.01


def test_rows_before_release_hide_the_released_object():
    keys = ("x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")
    pose = [0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0]
    rows = [{"episode": 3, "object": i, "role": role, **{f"before_{k}": v for k, v in zip(keys, values)},
             **{f"final_{k}": 9.0 for k in keys}}
            for i, (role, values) in enumerate([("manipuland", [math.nan] * 7), ("clutter", pose)])]
    out = rows_before_release(rows, "before", "manipuland")
    assert [out[0][f"final_{k}"] for k in ("x_m", "y_m", "z_m")] == list(HIDDEN_POSITION_M)
    assert [out[1][f"final_{k}"] for k in keys] == pose
    assert rows[1]["final_x_m"] == 9.0  # the input rows are left alone
    rows[1]["before_x_m"] = math.nan
    with pytest.raises(ValueError, match="episode 3 object 1: no before_\\* pose"):
        rows_before_release(rows, "before", "manipuland")


def test_predict_needs_and_uses_the_image_before(ycb_root, tmp_path, capsys):
    task = "stacking"
    assert run(ycb_root, "train", task, "--set", "train.epochs=1", "--set", "train.validation_share=0.3") == 0
    model = ycb_root / "models" / task / "model.pt"
    frame = next(f for f in frames(ycb_root, task) if f["flag"] == FLAG_OK)
    shape = (frame["height"], frame["width"])
    after, before = tmp_path / "after.png", tmp_path / "before.png"
    cv2.imwrite(str(after), np.frombuffer(frame["depth_mm"], "<u2").reshape(shape))
    cv2.imwrite(str(before), np.frombuffer(frame["before_depth_mm"], "<u2").reshape(shape))
    capsys.readouterr()
    assert main(["predict", str(model), str(after), "--root", str(ycb_root)]) != 0
    assert "reads the 'change' channel: pass --before IMAGE" in capsys.readouterr().err
    assert main(["predict", str(model), str(after), "--before", str(before), "--root", str(ycb_root), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(result["probabilities"]) == {"success", "failure"}  # no modes stage here: the instructor's classes
    assert math.isclose(sum(result["probabilities"].values()), 1.0, rel_tol=1e-5)
    # An ensemble with the raw-depth variant predicts alike from the union of their channels.
    quick = ("--set", "train.epochs=1", "--set", "train.validation_share=0.3")
    assert run(ycb_root, "train", task, "--variant", "stacking_raw_depth", *quick) == 0
    pair = ("--set", f"train.ensembles={{pair: {{task: {task}, members: [{task}, stacking_raw_depth]}}}}")
    assert run(ycb_root, "ensemble", task, "--variant", "pair", *pair) == 0
    ensemble = ycb_root / "models" / task / "ensembles" / "pair" / "model.pt"
    assert main(["predict", str(ensemble), str(after), "--before", str(before), "--root", str(ycb_root), "--json"]) == 0
    together = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(together["probabilities"]) == {"success", "failure"}
    assert math.isclose(sum(together["probabilities"].values()), 1.0, rel_tol=1e-5)
    # The same pair twice: the change channel of an image against itself is all zero.
    meta = {"task": task, "input_spec": {"channels": ["gx", "gy", "magnitude", "change"]},
            "plane_removal": {"enabled": False}, "preprocess": {"bitmap": {}}}
    depth = np.frombuffer(frame["depth_mm"], "<u2").reshape(shape).astype(np.float32) / 1000
    depth[depth == 0] = np.nan
    x = model_input(depth, _intrinsics(frame), meta, None, depth.copy())
    assert x.shape == (4, 128, 128) and np.all(x[3] == 0)
    with pytest.raises(InputError, match="--before: expected an image of the same size"):
        model_input(depth, _intrinsics(frame), meta, None, depth[:100])


def _intrinsics(frame: dict):
    from stages.depth.camera import Intrinsics

    return Intrinsics(width=frame["width"], height=frame["height"], fx=frame["fx"], fy=frame["fy"], cx=frame["cx"], cy=frame["cy"])


def test_container_distance_channel_in_preprocess_and_predict(ycb_root, tmp_path, capsys):
    """The channel from the episodes table's container box (preprocess) and from a --container
    file (predict) agree, and it tells the ground outside from the container's inside."""
    task = "clutter_placement"
    channels = ["gx", "gy", "magnitude", "change", "container_distance"]
    params = load_project_params(ycb_root / "params.yaml", [f"tasks.{task}.preprocess.channels=[{', '.join(channels)}]",
                                                           "preprocess.randomise.enabled=false"])
    out = tmp_path / "preprocessed"
    preprocess_from(StageContext("preprocess", params, ycb_root, task), ycb_root / "datasets" / task / "depth", out)
    data = PreprocessedDataset(out, target="pixels")
    assert data.channels == tuple(channels)
    distance, classes = data.x[:, 4].numpy(), data.y.numpy()
    assert (distance[classes == 0] > 0).mean() > 0.97  # the ground and nothing: outside the box
    # At full resolution the container's own surface lies within a wall's thickness of the
    # inner box, and the ground outside it, beyond.
    frame = next(f for f in frames(ycb_root, task) if f["flag"] == FLAG_OK)
    row = next(r for r in pq.read_table(ycb_root / "datasets" / task / "episodes" / "episodes.parquet").to_pylist()
               if r["episode"] == frame["episode"])
    box = ContainerBox.from_row(row)
    shape = (frame["height"], frame["width"])
    depth_mm = np.frombuffer(frame["depth_mm"], "<u2").reshape(shape)
    mask = np.frombuffer(frame["mask"], "u1").reshape(shape)
    pose = np.asarray(frame["world_to_camera"]).reshape(4, 4)
    full = container_distance(depth_mm, np.linalg.inv(pose), frame["fx"], frame["fy"], frame["cx"], frame["cy"], (0, 0),
                              box, scale_m=1.0)
    measured = depth_mm > 0
    on_container, on_ground = full[(mask == MASK_CONTAINER) & measured], full[(mask == MASK_GROUND) & measured]
    assert on_container.size > 500 and np.percentile(on_container, 98) < row["wall_thickness_m"] + 0.01  # metres
    assert on_container.min() < -0.02  # the floor, or the inner walls below the rim
    assert np.percentile(on_ground, 2) > 0
    # predict, given the container's pose in the camera frame, computes the same channel.
    pose = pose @ np.linalg.inv(box.world_to_container())
    container = tmp_path / "container.json"
    container.write_text(json.dumps({"pose_in_camera": pose.tolist(),
                                     "inner_size_m": [box.inner_x_m, box.inner_y_m, box.height_m]}))
    depth = depth_mm.astype(np.float32) / 1000
    depth[depth == 0] = np.nan
    stored = pq.read_table(sorted(out.glob("shard-*.parquet"))[0]).to_pylist()[0]
    assert stored["episode"] == frame["episode"]
    crop = ",".join(str(stored[k]) for k in ("crop_u_px", "crop_v_px", "crop_width_px", "crop_height_px"))
    meta = {"task": task, "input_spec": {"channels": ["gx", "container_distance"]}, "plane_removal": {"enabled": False},
            "preprocess": {"bitmap": {}}}
    x = model_input(depth, _intrinsics(frame), meta, crop, container=load_container(container))
    expected = np.frombuffer(stored["input"], "<f4").reshape(stored["input_shape"])[4]
    np.testing.assert_allclose(x[1], expected, atol=1e-4)
    with pytest.raises(InputError, match="reads the 'container_distance' channel: pass --container FILE"):
        model_input(depth, _intrinsics(frame), meta, crop)
    container.write_text(json.dumps({"pose_in_camera": np.eye(3).tolist(), "inner_size_m": [0.3, 0.2, 0.1]}))
    with pytest.raises(InputError, match="'pose_in_camera' must be a 4x4 rigid transform"):
        load_container(container)
