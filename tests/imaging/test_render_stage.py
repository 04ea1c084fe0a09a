"""Stages ``render`` and ``preprocess`` end to end on a tiny simulated dataset."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from cli.main import main
from pipeline.artefacts import read_parquet, read_provenance, table_digest, write_parquet
from pipeline.provenance import Provenance
from pipeline.runner import RunnerOptions
from pipeline.stage import StageContext
from schemas.depth import (
    CLASS_IGNORE,
    CLASSES_V1,
    FLAG_CAMERA_INSIDE,
    FLAG_OK,
    FLAG_SEES_NOTHING,
    FRAMES_MCAP_V2,
    FRAMES_V2,
    MASK_CONTAINER,
    MASK_GROUND,
    PREPROCESSED_V1,
)
from stages.catalogue import STAGES, load_project_params
from tests.conftest import write_params

TASK = "cuboid_placement"
EPISODES = 6
SHARD = ["--set", "render.shard_episodes=4"]  # 6 episodes: two shards of 4 and 2


def run(root: Path, stage: str, *args: str, workers: str = "0") -> int:
    return main(["run", stage, "--task", TASK, "--root", str(root), "--workers", workers, *SHARD, *args])


def summary(root: Path, stage: str, *overrides: str) -> dict:
    """Run a stage in this process and return its summary dict."""
    params = load_project_params(root / "params.yaml", ["render.shard_episodes=4", *overrides])
    return STAGES.get(stage).load()(StageContext(stage, params, root, TASK, RunnerOptions(workers=0)))


@pytest.fixture(scope="module")
def episodes(tmp_path_factory) -> Path:
    """A project root with 6 simulated episodes and their features."""
    root = tmp_path_factory.mktemp("episodes")
    write_params(root, episodes=EPISODES)
    assert run(root, "simulate") == 0 and run(root, "features") == 0
    return root


def copy_of(root: Path, dest: Path) -> Path:
    shutil.copytree(root, dest)
    return dest


@pytest.fixture(scope="module")
def rendered(episodes, tmp_path_factory) -> Path:
    """The dataset rendered and preprocessed in this process."""
    root = copy_of(episodes, tmp_path_factory.mktemp("rendered") / "root")
    assert run(root, "render") == 0 and run(root, "preprocess") == 0
    return root


def frames(root: Path) -> list[dict]:
    files = sorted((root / "datasets" / TASK / "depth").glob("frames-*.parquet"))
    return [row for f in files for row in read_parquet(f, FRAMES_V2).to_pylist()]


def test_render_writes_depth_masks_and_cameras(rendered):
    depth_dir = rendered / "datasets" / TASK / "depth"
    assert sorted(p.name for p in depth_dir.iterdir()) == [
        "MANIFEST.json", "frames-00000.mcap", "frames-00000.parquet", "frames-00001.mcap", "frames-00001.parquet"]
    rows = frames(rendered)
    assert [r["episode"] for r in rows] == list(range(EPISODES))  # every episode ended ok here
    provenance = read_provenance(depth_dir / "frames-00000.parquet")
    assert provenance.stage == "render" and f"datasets/{TASK}/episodes/episodes.parquet" in provenance.inputs
    for row in rows:
        assert row["flag"] == FLAG_OK
        depth = np.frombuffer(row["depth_mm"], "<u2").reshape(row["height"], row["width"])
        mask = np.frombuffer(row["mask"], "u1").reshape(row["height"], row["width"])
        assert set(np.unique(mask)) <= set(range(3 + row["n_objects"])) and MASK_CONTAINER in mask
        assert not depth[mask == 0].any()  # no measurement where the ray cast hit nothing
        assert 0.05 < row["valid_share"] == pytest.approx(np.count_nonzero(depth) / depth.size)
        valid = depth[depth > 0]
        assert valid.min() >= 500 and valid.max() <= 6000  # the Kinect's range, mm
        # Plane removal (on for cuboid_placement): the ground is gone, the container is not.
        assert np.count_nonzero(depth[mask == MASK_GROUND]) < 0.1 * np.count_nonzero(mask == MASK_GROUND)
        assert np.count_nonzero(depth[mask == MASK_CONTAINER]) > 0.5 * np.count_nonzero(mask == MASK_CONTAINER)
        assert row["plane_error_deg"] < 2.0 and row["plane_d"] == pytest.approx(row["camera_z_m"], abs=0.03)
        world_to_camera = np.array(row["world_to_camera"]).reshape(4, 4)
        camera = np.array([row["camera_x_m"], row["camera_y_m"], row["camera_z_m"]])
        assert np.allclose(world_to_camera[:3, :3] @ camera + world_to_camera[:3, 3], 0.0, atol=1e-9)
        target = world_to_camera @ np.array([row["target_x_m"], row["target_y_m"], row["target_z_m"], 1.0])
        assert np.allclose(target[:3], [0, 0, row["distance_m"]], atol=1e-9)  # looks at its target


def test_mcap_view_holds_every_frame(rendered):
    path = rendered / "datasets" / TASK / "depth" / "frames-00000.mcap"
    assert read_provenance(path).schema == FRAMES_MCAP_V2.name
    rows = {r["episode"]: r for r in frames(rendered)}
    topics: dict[str, int] = {}
    with open(path, "rb") as handle:
        for _, channel, message, decoded in make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
            episode = message.log_time // 100_000_000
            if channel.topic == "/depth/image":
                assert decoded.encoding == "16UC1" and bytes(decoded.data) == rows[episode]["depth_mm"]
            if channel.topic == "/depth/calibration":
                assert list(decoded.K)[0] == rows[episode]["fx"] and decoded.width == rows[episode]["width"]
    assert topics == {t: 4 for t in ("/tf", "/depth/calibration", "/depth/image", "/depth/instances", "/depth/points")}


def test_preprocess_writes_network_inputs_and_targets(rendered):
    out = rendered / "datasets" / TASK / "preprocessed"
    classes = read_parquet(out / "classes.parquet", CLASSES_V1).to_pylist()
    names = [c["name"] for c in classes]
    assert names == ["background", "container", "success", "failure"]  # no modes.parquet: the fallback
    tables = [read_parquet(out / f"shard-0000{i}.parquet", PREPROCESSED_V1) for i in (0, 1)]
    rows = [r for t in tables for r in t.to_pylist()]
    assert len(rows) == EPISODES
    for row in rows:
        assert row["input_shape"] == [3, 128, 128] and row["input_dtype"] == "<f4"
        assert row["channels"] == "gx,gy,magnitude"
        x = np.frombuffer(row["input"], row["input_dtype"]).reshape(row["input_shape"])
        assert np.isfinite(x).all() and x.min() >= -1.0 and x.max() <= 1.0 and x[0].std() > 0
        mode_map = np.frombuffer(row["mode_map"], "u1").reshape(row["mode_map_shape"])
        assert set(np.unique(mode_map)) <= set(range(len(names))) | {CLASS_IGNORE} and 1 in mode_map
        assert (row["image_class"] is not None) == (row["n_objects"] == 1)
        if row["image_class"] is not None:
            assert names[row["image_class"]] == row["image_mode"]


def test_raw_depth_channel_for_the_variant(rendered, tmp_path):
    root = copy_of(rendered, tmp_path / "root")
    result = summary(root, "preprocess", f"tasks.{TASK}.preprocess.channels=[gx, gy, magnitude, depth]",
                     "preprocess.bitmap.bit_depth=12")
    assert result["images"] == EPISODES and "4 x 128 x 128 float32 (gx,gy,magnitude,depth)" in result["input"]
    row = pq.read_table(root / "datasets" / TASK / "preprocessed" / "shard-00000.parquet").to_pylist()[0]
    x = np.frombuffer(row["input"], "<f4").reshape(row["input_shape"])
    assert row["channels"] == "gx,gy,magnitude,depth" and x.shape[0] == 4
    assert x[3].min() >= -1.0 and x[3].max() > -0.9  # heights, not gradients


def test_a_task_can_have_a_crop_of_its_own(rendered, tmp_path):
    wide = copy_of(rendered, tmp_path / "wide")
    result = summary(wide, "preprocess", f"tasks.{TASK}.preprocess.bitmap={{crop_margin: 0.5, output_px: [64, 64]}}")
    assert "3 x 64 x 64 float32" in result["input"]
    default = copy_of(rendered, tmp_path / "default")
    summary(default, "preprocess")
    widths = [[r["crop_width_px"] for r in pq.read_table(root / "datasets" / TASK / "preprocessed" / "shard-00000.parquet").to_pylist()]
              for root in (wide, default)]
    assert np.allclose(np.divide(*widths), (1 + 2 * 0.5) / (1 + 2 * 0.15), rtol=0.02)  # the side: 1 + 2 margins


def test_mode_targets_come_from_modes_parquet(rendered, tmp_path):
    import pyarrow as pa

    from schemas.modes import MODES_V1

    root = copy_of(rendered, tmp_path / "root")
    features = pq.read_table(root / "datasets" / TASK / "features.parquet").to_pylist()
    keys = ["success" if f["success"] else ("outside" if f["object"] % 2 else "noise") for f in features]
    table = pa.table({"placement": [f["placement"] for f in features], "episode": [f["episode"] for f in features],
                      "object": [f["object"] for f in features], "mode": keys})
    write_parquet(root / "datasets" / TASK / "modes" / "modes.parquet", table, MODES_V1,
                  Provenance("", 0, "modes", "test"))
    result = summary(root, "preprocess")
    assert result["targets from"] == "modes/modes.parquet"
    names = [c["name"] for c in read_parquet(root / "datasets" / TASK / "preprocessed" / "classes.parquet", CLASSES_V1).to_pylist()]
    expected = [k for k in ("success", "outside", "noise") if k in keys]
    assert names == ["background", "container", *expected]  # success first, noise last


def test_a_frame_that_sees_nothing_is_flagged_not_written_empty(rendered, tmp_path):
    root = copy_of(rendered, tmp_path / "root")
    # Everything in view is nearer than the sensor's (overridden) minimum range.
    result = summary(root, "render", "render.kinect.min_range_m=5.9")
    assert result["flagged sees_nothing"] == EPISODES and result["valid-pixel share (ok frames)"] == 0.0
    for row in frames(root):
        assert row["flag"] == FLAG_SEES_NOTHING and row["valid_share"] == 0.0 and not any(row["depth_mm"])
    assert summary(root, "preprocess")["images"] == 0


def test_a_camera_inside_an_object_is_flagged(episodes):
    from stages.imaging.render import TaskCamera, render_frame

    params = load_project_params(episodes / "params.yaml")
    camera = TaskCamera.of(params.render, params.tasks.cuboid_placement.render, TASK)
    row = pq.read_table(episodes / "datasets" / TASK / "episodes" / "episodes.parquet").to_pylist()[0]
    objects = [o for o in pq.read_table(episodes / "datasets" / TASK / "episodes" / "objects.parquet").to_pylist()
               if o["episode"] == row["episode"]]
    # Straight below the target (the container's mid-height) by enough to sit in its floor slab.
    drop = row["container_height_m"] / 2 + row["wall_thickness_m"] / 2
    view = params.render.viewpoint.model_copy(update={"distance_m": (drop, drop), "elevation_deg": (-90.0, -90.0),
                                                      "target_jitter_m": 0.0})
    render = params.render.model_copy(update={"viewpoint": view})
    camera = TaskCamera.of(render, params.tasks.cuboid_placement.render, TASK)
    frame, image = render_frame(TASK, row, tuple(objects), params.simulate.physics, render, camera, params.simulate.seed)
    assert frame["flag"] == FLAG_CAMERA_INSIDE and frame["valid_share"] == 0.0 and not image.depth_mm.any()


def test_inconsistent_intrinsics_fail_before_any_work(episodes, tmp_path, capsys):
    root = copy_of(episodes, tmp_path / "root")
    assert run(root, "render", "--set", "render.intrinsics.cx=700") == 2
    assert run(root, "render", "--set", "render.intrinsics.fy=0") == 2
    err = capsys.readouterr().err
    assert "render.intrinsics" in err and "principal point" in err and "greater than 0" in err
    assert not (root / "datasets" / TASK / "depth").exists()


def _digests(root: Path) -> dict[str, str]:
    out = {}
    for folder in ("depth", "preprocessed"):
        for path in sorted((root / "datasets" / TASK / folder).iterdir()):
            out[f"{folder}/{path.name}"] = (table_digest(pq.read_table(path)) if path.suffix == ".parquet"
                                            else hashlib.sha256(path.read_bytes()).hexdigest())
    return out


@pytest.mark.slow
def test_two_dask_workers_give_the_same_dataset(rendered, episodes, tmp_path):
    import logging

    from distributed import Client, LocalCluster

    root = copy_of(episodes, tmp_path / "root")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster):
        for stage in ("render", "preprocess"):
            assert main(["run", stage, "--task", TASK, "--root", str(root), *SHARD,
                         "--scheduler", cluster.scheduler_address]) == 0
    assert _digests(root) == _digests(rendered)  # the in-process run: one process, no dask


def test_render_seed_gives_other_views_and_noise_of_the_same_scene(episodes):
    from stages.imaging.render import TaskCamera, render_frame

    params = load_project_params(episodes / "params.yaml")
    camera = TaskCamera.of(params.render, params.tasks.cuboid_placement.render, TASK)
    row = pq.read_table(episodes / "datasets" / TASK / "episodes" / "episodes.parquet").to_pylist()[1]
    objects = tuple(o for o in pq.read_table(episodes / "datasets" / TASK / "episodes" / "objects.parquet").to_pylist()
                    if o["episode"] == row["episode"])
    frames = [render_frame(TASK, row, objects, params.simulate.physics, params.render.model_copy(update={"seed": s}),
                           camera, params.simulate.seed)[0] for s in (0, 0, 1)]
    assert frames[0] == frames[1]  # deterministic
    assert frames[2]["distance_m"] != frames[0]["distance_m"] and frames[2]["depth_mm"] != frames[0]["depth_mm"]
    assert frames[2]["flag"] == FLAG_OK


def test_a_task_can_have_a_viewpoint_of_its_own(episodes, tmp_path):
    root = copy_of(episodes, tmp_path / "root")
    override = f"tasks.{TASK}.render.viewpoint={{distance_m: [0.8, 0.9], elevation_deg: [80.0, 85.0]}}"
    params = load_project_params(root / "params.yaml", [override])
    own = params.tasks.cuboid_placement.render.viewpoint_within(params.render.viewpoint, TASK)
    assert own.distance_m == (0.8, 0.9)
    assert own.azimuth_deg == params.render.viewpoint.azimuth_deg  # the rest: render.viewpoint's
    assert params.tasks.stacking.render.viewpoint_within(params.render.viewpoint, "stacking") == params.render.viewpoint
    summary(root, "render", override)
    for row in frames(root):
        assert 0.8 <= row["distance_m"] <= 0.9 and 80.0 <= row["elevation_deg"] <= 85.0


@pytest.mark.parametrize(("override", "expected"), [
    ("cuboid_placement.render.viewpoint={distance_m: [1.2, 0.9]}",
     "tasks.cuboid_placement.render.viewpoint = {'distance_m': [1.2, 0.9]}: distance_m: Value error, min 1.2 is above max 0.9"),
    ("cuboid_placement.render.viewpoint={distanse_m: [1.0, 1.2]}", "distanse_m: Extra inputs are not permitted"),
    ("cuboid_placement.render.viewpont={distance_m: [1.0, 1.2]}", "render.viewpont: unknown key. Did you mean 'viewpoint'?"),
])
def test_a_bad_task_viewpoint_fails_before_any_work(episodes, tmp_path, capsys, override, expected):
    root = copy_of(episodes, tmp_path / "root")
    assert run(root, "render", "--set", f"tasks.{override}") == 2
    err = capsys.readouterr().err
    assert expected in err
    assert not (root / "datasets" / TASK / "depth").exists()
