"""The shard store: a grown dataset reuses every unchanged shard and is byte for byte the one
built fresh; a corrupt, foreign or half-written entry is never reused."""

from __future__ import annotations

import hashlib
import multiprocessing
import socket
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipeline.runner import Shard
from pipeline.shard_store import STORE_DIR, ShardStore, canonical, shard_key
from tests.conftest import write_params

TASK = "cuboid_placement"
STAGES = ("simulate", "features", "render", "preprocess")


def _params(root: Path, episodes: int) -> None:
    """The tiny params with shards of 4 episodes everywhere, so a few shards make a dataset."""
    path = write_params(root, episodes=episodes)
    params = yaml.safe_load(path.read_text())
    params["simulate"]["shard_episodes"] = 4
    params["render"]["shard_episodes"] = 4
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def _build(outcome, capsys, root: Path) -> dict[str, str]:
    """Run the stages in-process; each stage's printed summary, by stage."""
    printed = {}
    for stage in STAGES:
        capsys.readouterr()
        assert outcome("run", stage, "--task", TASK, "--root", root, "--workers", "0") == 0, stage
        captured = capsys.readouterr()
        printed[stage] = captured.out + captured.err
    return printed


def _files(root: Path) -> dict[str, str]:
    folder = root / "datasets" / TASK
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _count(summary: str, line: str) -> int:
    """The number on the summary table's row ``line``."""
    row = next(r for r in summary.splitlines() if line in r)
    return int(row.split("│")[2].strip())


@pytest.mark.sim
def test_a_grown_dataset_is_the_fresh_one_and_pays_only_for_new_shards(tmp_path, outcome, capsys, monkeypatch):
    monkeypatch.delenv("OUTCOME_SHARD_STORE", raising=False)
    monkeypatch.setenv("COLUMNS", "400")  # the summary table unwrapped: a rejected entry's path on one line
    grown, fresh = tmp_path / "grown", tmp_path / "fresh"
    _params(grown, 8)
    _build(outcome, capsys, grown)
    _params(grown, 16)
    printed = _build(outcome, capsys, grown)
    _params(fresh, 16)
    _build(outcome, capsys, fresh)
    assert _files(grown) == _files(fresh)  # every file, MANIFEST.json and provenance included
    assert (_count(printed["simulate"], "shards reused"), _count(printed["simulate"], "shards computed")) == (2, 2)
    frames = len(list((grown / "datasets" / TASK / "depth").glob("frames-*.parquet")))
    for stage in ("render", "preprocess"):  # the shards of the first 8 episodes' frames, and their inputs
        reused, computed = _count(printed[stage], "shards reused"), _count(printed[stage], "shards computed")
        assert reused >= 1 and reused + computed == frames, printed[stage]

    # A corrupt entry (one flipped byte), a tampered one (a file changed, the zip rebuilt around
    # it) and a foreign one (another key's entry) are named, recomputed and replaced; the
    # dataset comes out the same.
    before = _files(grown)
    entries = sorted((grown / STORE_DIR / "simulate").glob("*.zip"))
    assert len(entries) == 4
    corrupt, tampered, foreign = entries[:3]
    with zipfile.ZipFile(corrupt) as archive:
        member = archive.getinfo("trajectories.mcap")
    blob = bytearray(corrupt.read_bytes())
    blob[member.header_offset + 30 + len(member.filename) + member.file_size // 2] ^= 0xFF
    corrupt.write_bytes(bytes(blob))
    with zipfile.ZipFile(tampered) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    members["episodes.arrow"] = members["episodes.arrow"][:-8] + bytes(8)
    with zipfile.ZipFile(tampered, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    foreign.write_bytes(entries[3].read_bytes())
    capsys.readouterr()
    assert outcome("run", "simulate", "--task", TASK, "--root", grown, "--workers", "0") == 0
    summary = "".join(capsys.readouterr())
    assert _count(summary, "shards reused") == 1 and _count(summary, "shards computed") == 3
    assert f"{corrupt}: not a readable shard store entry (BadZipFile: Bad CRC-32" in summary  # by path, and why
    assert f"{tampered}: its file episodes.arrow has sha256" in summary
    assert f"{foreign}: a foreign entry" in summary
    assert _files(grown) == before
    store = ShardStore.of(grown, "simulate")
    assert all(store.load(entry.stem) is not None for entry in entries)  # replaced by good ones
    assert store.rejected == []


def test_a_half_written_entry_is_never_read_and_a_dead_writers_is_removed(tmp_path):
    store = ShardStore.of(tmp_path, "simulate")
    store.save("k" * 64, {"a.bin": b"data"})
    dead = store.folder / f".{'j' * 64}.zip.tmp-999999999@{socket.gethostname()}-0badc0de"
    dead.write_bytes(b"PK half an entry")
    assert store.load("j" * 64) is None and store.rejected == []  # no entry under the key: nothing to reject
    store.remove_leftovers()
    assert not dead.exists()
    assert store.load("k" * 64) == {"a.bin": b"data"}


def _save_many(folder: str, payload: bytes) -> None:
    store = ShardStore(Path(folder), "simulate")
    for _ in range(30):
        store.save("c" * 64, {"shard.bin": payload})


def test_concurrent_writers_of_one_key_leave_a_whole_entry(tmp_path):
    payload = bytes(range(256)) * 4096  # 1 MiB: a write takes long enough to overlap
    context = multiprocessing.get_context("fork")
    writers = [context.Process(target=_save_many, args=(str(tmp_path), payload)) for _ in range(2)]
    for writer in writers:
        writer.start()
    store = ShardStore(tmp_path, "simulate")
    seen = 0
    while any(w.is_alive() for w in writers):
        files = store.load("c" * 64)
        seen += files is not None
        assert files in (None, {"shard.bin": payload})
    for writer in writers:
        writer.join()
        assert writer.exitcode == 0
    assert store.rejected == [] and store.load("c" * 64) == {"shard.bin": payload}
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_keys_cover_the_range_and_parts_and_refuse_what_they_cannot_hash():
    shard = Shard(0, 0, 4)
    key = shard_key("simulate", "stages.placement.simulate", shard, task=TASK, seed=0)
    assert key == shard_key("simulate", "stages.placement.simulate", Shard(5, 0, 4), task=TASK, seed=0)
    assert key != shard_key("simulate", "stages.placement.simulate", Shard(0, 0, 3), task=TASK, seed=0)
    assert key != shard_key("simulate", "stages.placement.simulate", shard, task=TASK, seed=1)
    assert key != shard_key("render", "stages.placement.simulate", shard, task=TASK, seed=0)
    assert canonical(0.1) != canonical(float(np.nextafter(0.1, 1.0)))  # floats exactly
    with pytest.raises(TypeError, match="object"):
        canonical(object())


def test_the_store_can_be_turned_off(tmp_path, monkeypatch):
    monkeypatch.setenv("OUTCOME_SHARD_STORE", "off")
    store = ShardStore.of(tmp_path, "render")
    store.save("k" * 64, {"a": b"1"})
    assert store.load("k" * 64) is None and not (tmp_path / STORE_DIR).exists()
    assert store.summary()["shard store"].startswith("off")
