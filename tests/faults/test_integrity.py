"""Faults injected into real artefacts: each ends in a clear error naming the file, or in intact data.

A small cuboid_placement_single project (simulate, features, modes, render, preprocess) is
built once; each test damages a copy of it the way a user, a disk or a second shell would,
and runs the real CLI (``outcome`` processes where a second process or a kill is the point).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cli.main import main
from pipeline.atomic import staged_dir
from pipeline.errors import SchemaError
from pipeline.locks import lock_path
from pipeline.manifest import MANIFEST_NAME, folder_manifest
from pipeline.paths import TaskPaths
from stages.models.data import PreprocessedDataset
from tests.conftest import write_params

TASK = "cuboid_placement_single"
OUTCOME = str(Path(sys.executable).parent / "outcome")
STAGES = ("simulate", "features", "modes", "render", "preprocess")
MODES = ("--set", "modes.min_samples=[5, 10]", "--set", "labels.orphans=warn")


def _env() -> dict[str, str]:
    return {**os.environ, "OUTCOME_WORKERS": "0"}


def _outcome(*args) -> subprocess.CompletedProcess:
    return subprocess.run([OUTCOME, *map(str, args)], check=False, capture_output=True, text=True, env=_env(), timeout=600)


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("faults")
    write_params(root)
    for stage in STAGES:
        assert main(["run", stage, "--task", TASK, "--root", str(root), "--workers", "0", *MODES]) == 0, stage
    return root


@pytest.fixture
def copy(project, tmp_path) -> TaskPaths:
    """A private copy of the project, to damage."""
    root = tmp_path / "project"
    shutil.copytree(project, root)
    return TaskPaths(root, TASK)


def _flip_byte(path: Path, at: float = 0.5) -> None:
    data = bytearray(path.read_bytes())
    data[int(len(data) * at)] ^= 0xFF
    path.write_bytes(bytes(data))


def _verify(root: Path, *paths) -> subprocess.CompletedProcess:
    return _outcome("verify", *(paths or ("--all",)), "--root", root)


def test_the_built_project_verifies_clean(project):
    result = _verify(project)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "no problems" in result.stderr
    manifest = json.loads((TaskPaths(project, TASK).depth_dir / MANIFEST_NAME).read_text())
    frames = [name for name in manifest["files"] if name.endswith(".parquet")]
    assert frames and all(manifest["files"][name]["schema"].startswith("depth.frames@") for name in frames)
    assert manifest["episodes"]["count"] == sum(manifest["files"][name]["rows"] for name in frames)


def test_a_deleted_depth_shard_stops_preprocess_naming_it(copy, capsys):
    missing = copy.depth_dir / "frames-00000.parquet"
    missing.unlink()
    assert main(["run", "preprocess", "--task", TASK, "--root", str(copy.root), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "missing" in err
    assert (copy.preprocessed_dir / MANIFEST_NAME).exists()  # the old output is untouched


def test_a_deleted_preprocessed_shard_stops_training_data_naming_it(copy):
    shard = min(copy.preprocessed_dir.glob("shard-*.parquet"))
    shard.unlink()
    with pytest.raises(SchemaError, match=f"{shard.name}: missing"):
        PreprocessedDataset(copy.preprocessed_dir, target="image")


def test_an_extra_file_in_a_folder_is_named(copy, capsys):
    extra = copy.episodes_dir / "shard-00099.mcap"
    shutil.copy(copy.episodes_dir / "shard-00000.mcap", extra)
    assert main(["show", str(copy.episodes_dir)]) == 2
    assert f"{extra}: not listed" in capsys.readouterr().err


def test_a_flipped_byte_in_a_parquet_page_is_found_by_readers_and_verify(copy):
    shard = min(copy.preprocessed_dir.glob("shard-*.parquet"))
    _flip_byte(shard, 0.3)
    with pytest.raises(SchemaError, match="contents changed"):
        PreprocessedDataset(copy.preprocessed_dir, target="image")
    # Without the manifest, the page checksum still catches it.
    (copy.preprocessed_dir / MANIFEST_NAME).unlink()
    result = _verify(copy.root, shard)
    assert result.returncode == 1
    assert f"{shard}: unreadable or corrupt" in result.stdout and "CRC" in result.stdout


def test_a_flipped_byte_in_an_mcap_chunk_is_found_by_verify_and_show(copy, capsys):
    shard = copy.episodes_dir / "shard-00001.mcap"
    _flip_byte(shard)
    result = _verify(copy.root)
    assert result.returncode == 1
    assert f"{shard}: contents changed" in result.stdout
    assert f"{shard}: unreadable or corrupt" in result.stdout
    assert main(["show", str(copy.episodes_dir)]) == 2
    assert "contents changed" in capsys.readouterr().err


def test_a_truncated_file_is_named_by_every_reader(copy, capsys):
    table = copy.episodes_table
    table.write_bytes(table.read_bytes()[: table.stat().st_size // 2])
    assert main(["run", "render", "--task", TASK, "--root", str(copy.root), "--workers", "0"]) == 2
    assert str(table) in capsys.readouterr().err
    result = _verify(copy.root)
    assert result.returncode == 1 and f"{table}:" in result.stdout


def test_an_input_changed_after_its_output_was_made_breaks_the_chain(copy):
    features = pq.read_table(copy.features)
    pq.write_table(features.slice(1), copy.features)  # features rewritten behind preprocess's back
    result = _verify(copy.root)
    assert result.returncode == 1
    assert f"its input datasets/{TASK}/features.parquet changed" in result.stdout


def test_a_second_writer_fails_at_once_naming_the_first_and_the_data_stays_whole(copy):
    first = subprocess.Popen([OUTCOME, "run", "simulate", "--task", TASK, "--root", str(copy.root),
                              "--set", f"tasks.{TASK}.episodes=3000"], env=_env(),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lock = lock_path(copy.episodes_dir)
    deadline = time.monotonic() + 60
    while not lock.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    second = _outcome("run", "simulate", "--task", TASK, "--root", copy.root, "--set", f"tasks.{TASK}.episodes=200")
    assert first.wait(timeout=600) == 0, first.stderr.read()
    assert second.returncode == 2
    assert f"another run is writing it: process {first.pid}" in second.stderr
    assert "Traceback" not in second.stderr
    manifest = folder_manifest(copy.episodes_dir, hashed=True)
    assert manifest.episodes["count"] == 3000 == pq.read_metadata(copy.episodes_table).num_rows
    assert len(manifest.files("shard-*.mcap")) == 3000 // 8 and not lock.exists()


def test_kill_9_leaves_the_old_output_and_a_rerun_takes_over_the_stale_lock(copy):
    before = (copy.episodes_dir / MANIFEST_NAME).read_bytes()
    writer = subprocess.Popen([OUTCOME, "run", "simulate", "--task", TASK, "--root", str(copy.root),
                               "--set", f"tasks.{TASK}.episodes=3000"], env=_env(),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    partials = copy.dataset.glob(".episodes.partial-*")
    deadline = time.monotonic() + 60
    while not list(copy.dataset.glob(".episodes.partial-*/shard-00001.mcap")) and time.monotonic() < deadline:
        time.sleep(0.05)
    writer.send_signal(signal.SIGKILL)
    writer.wait()
    assert list(partials) and lock_path(copy.episodes_dir).exists()  # what a kill -9 leaves
    assert (copy.episodes_dir / MANIFEST_NAME).read_bytes() == before
    folder_manifest(copy.episodes_dir, hashed=True)  # the old folder, whole
    again = _outcome("run", "simulate", "--task", TASK, "--root", copy.root)
    assert again.returncode == 0, again.stderr
    assert not list(copy.dataset.glob(".episodes.*")) and not lock_path(copy.episodes_dir).exists()


def test_an_old_folder_that_cannot_be_deleted_is_not_lost(tmp_path):
    final = tmp_path / "out"
    with staged_dir(final) as out:
        (out / "old.txt").write_text("old")
    pinned = final / "old.txt"
    if subprocess.run(["chattr", "+i", str(pinned)], check=False, capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not available here (needs root and a file system with attributes)")
    try:
        with staged_dir(final) as out:
            (out / "new.txt").write_text("new")
        assert (final / "new.txt").read_text() == "new"
        folder_manifest(final, hashed=True)
        leftovers = list(tmp_path.glob(".out.old-*"))
        assert [p.name for p in leftovers[0].iterdir()] == ["old.txt"]  # aside, not half-deleted over the new
    finally:
        for path in tmp_path.glob(".out.old-*/old.txt"):
            subprocess.run(["chattr", "-i", str(path)], check=False)


@pytest.mark.slow
def test_kill_9_of_dvc_repro_then_a_rerun_never_mixes_two_runs(tmp_path):
    from tests.test_dvc_pipeline import _copy_project, _dvc

    _copy_project(tmp_path)
    write_params(tmp_path)
    params = tmp_path / "params.yaml"
    params.write_text(params.read_text().replace("cuboid_placement_single:\n    episodes: 24",
                                                 "cuboid_placement_single:\n    episodes: 3000"))
    paths = TaskPaths(tmp_path, TASK)
    stage = f"simulate@{TASK}"
    bin_dir = Path(sys.executable).parent
    repro = subprocess.Popen([str(bin_dir / "dvc"), "repro", stage], cwd=tmp_path, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, env={**_env(), "PATH": f"{bin_dir}:{os.environ['PATH']}"})
    lock = lock_path(paths.episodes_dir)
    deadline = time.monotonic() + 120
    while not lock.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    holder = json.loads(lock.read_text())["pid"]
    repro.send_signal(signal.SIGKILL)  # dvc dies; its 'outcome run' child goes on writing
    repro.wait()
    rerun = _dvc(tmp_path, "repro", stage)
    assert rerun.returncode != 0
    assert f"another run is writing it: process {holder}" in rerun.stdout + rerun.stderr
    while lock.exists() and time.monotonic() < deadline + 300:  # the orphan finishes its run
        time.sleep(0.2)
    final = _dvc(tmp_path, "repro", stage)
    assert final.returncode == 0, final.stdout + final.stderr
    assert pq.read_metadata(paths.episodes_table).num_rows == 3000
    assert _verify(tmp_path, paths.episodes_dir).returncode == 0
