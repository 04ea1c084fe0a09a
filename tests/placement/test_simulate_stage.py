"""The simulate and features stages end to end on a real dask LocalCluster."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from pipeline.artefacts import table_digest
from pipeline.errors import StageError
from pipeline.paths import TaskPaths
from pipeline.runner import RunnerOptions, make_shards, run_shards
from tests.conftest import write_params

pytestmark = [pytest.mark.sim, pytest.mark.slow]
TASK = "cuboid_placement"


def _digests(root: Path) -> dict[str, str]:
    paths = TaskPaths(root, TASK)
    return {p.name: table_digest(pq.read_table(p)) for p in (paths.episodes_table, paths.objects_table, paths.features)}


def _build(outcome, root: Path, *extra: str) -> None:
    assert outcome("run", "simulate", "--task", TASK, "--root", root, *extra) == 0
    assert outcome("run", "features", "--task", TASK, "--root", root) == 0


def test_same_tables_whatever_workers_and_shards(tmp_path, outcome):
    roots = {name: tmp_path / name for name in ("one_worker", "two_workers", "other_shards")}
    for root in roots.values():
        write_params(root)
    _build(outcome, roots["one_worker"], "--workers", "1")
    _build(outcome, roots["two_workers"], "--workers", "2")
    _build(outcome, roots["other_shards"], "--workers", "0", "--set", "simulate.shard_episodes=5")
    reference = _digests(roots["one_worker"])
    assert _digests(roots["two_workers"]) == reference
    assert _digests(roots["other_shards"]) == reference
    # Same params (shard size aside): the Parquet files are the same bytes too.
    one, two = (TaskPaths(r, TASK).episodes_table.read_bytes() for r in (roots["one_worker"], roots["two_workers"]))
    assert one == two
    # Another seed gives another dataset.
    write_params(tmp_path / "seed1")
    _build(outcome, tmp_path / "seed1", "--workers", "0", "--set", "simulate.seed=1")
    assert _digests(tmp_path / "seed1")["episodes.parquet"] != reference["episodes.parquet"]


def test_shards_hold_foxglove_trajectories(tiny_root, outcome, capsys):
    _build(outcome, tiny_root, "--workers", "0")
    paths = TaskPaths(tiny_root, TASK)
    shards = sorted(paths.episodes_dir.glob("shard-*.mcap"))
    assert [s.name for s in shards] == ["shard-00000.mcap", "shard-00001.mcap", "shard-00002.mcap"]
    with open(shards[0], "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        topics: dict[str, int] = {}
        last_time = -1
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
            assert message.log_time >= last_time
            last_time = message.log_time
            if channel.topic == "/scene":
                assert schema.name == "foxglove.SceneUpdate"
                assert any(e.id.endswith("/container/floor") for e in decoded.entities)
                assert all(len(e.cubes) == 1 for e in decoded.entities)
            else:
                assert schema.name == "foxglove.FrameTransforms"
    episodes = pq.read_table(paths.episodes_table).slice(0, 8)
    assert topics["/scene"] == 8  # one per episode of the shard
    # At 20 Hz, an episode of duration T gives about 20 T transform messages (+ start and end).
    expected = sum(int(t * 20) + 2 for t in episodes.column("settle_time_s").to_pylist()) + 8
    assert abs(topics["/tf"] - expected) <= 16
    assert outcome("show", paths.episodes_dir) == 0
    shown = capsys.readouterr().out
    assert "placement.episodes@1" in shown and "foxglove.FrameTransforms" in shown and "rows: 24" in shown


def test_bad_episodes_are_counted_kept_and_excluded(tiny_root, outcome, capsys):
    _build(outcome, tiny_root, "--workers", "0", "--set", "simulate.physics.time_limit_s=0.3",
           "--set", "simulate.max_failure_share=1.0")
    paths = TaskPaths(tiny_root, TASK)
    episodes = pq.read_table(paths.episodes_table)
    statuses = episodes.column("status").to_pylist()
    assert len(statuses) == 24 and "timeout" in statuses
    features = pq.read_table(paths.features)
    kept = {e for e, s in zip(episodes.column("episode").to_pylist(), statuses) if s == "ok"}
    assert set(features.column("episode").to_pylist()) <= kept
    assert "excluded timeout" in capsys.readouterr().err
    # Above the allowed share, the stage fails and leaves the previous dataset in place.
    before = paths.episodes_table.read_bytes()
    assert outcome("run", "simulate", "--task", TASK, "--root", tiny_root, "--workers", "0",
                   "--set", "simulate.physics.time_limit_s=0.3") == 2
    assert "max_failure_share" in capsys.readouterr().err
    assert paths.episodes_table.read_bytes() == before


def test_failing_shard_is_retried_then_reported_with_its_episodes(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", str(Path(__file__).parent) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    sys.path.insert(0, str(Path(__file__).parent))
    from faulty_work import fail_on_second_shard

    shards = make_shards(9, 3)
    done = []
    with pytest.raises(StageError) as error:
        for shard, result in run_shards(fail_on_second_shard, shards, RunnerOptions(workers=2, retries=1), "faulty"):
            done.append(result)
    assert sorted(done) == [[0, 1, 2], [6, 7, 8]]
    assert "shard 1 (episodes 3..5): ValueError: simulated fault" in str(error.value)
    assert "after 1 retries" in str(error.value)


def test_kill_during_simulate_leaves_nothing_that_looks_complete(tmp_path, outcome):
    write_params(tmp_path, episodes=4000)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "cli.main", "run", "simulate", "--task", TASK, "--root", str(tmp_path), "--workers", "1"]
    process = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    dataset = tmp_path / "datasets" / TASK
    deadline = time.time() + 120
    while time.time() < deadline and not any(dataset.glob(".episodes.partial-*/shard-*.mcap")):
        time.sleep(0.2)
    assert any(dataset.glob(".episodes.partial-*/shard-*.mcap")), "the run never wrote a shard"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=30)
    assert not (dataset / "episodes").exists()
    # The next run completes and clears the leftovers.
    write_params(tmp_path)
    _build(outcome, tmp_path, "--workers", "0")
    assert pq.read_table(TaskPaths(tmp_path, TASK).episodes_table).num_rows == 24
    assert not list(dataset.glob(".episodes.partial-*"))
