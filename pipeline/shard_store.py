"""The shard store: every shard a stage made, kept under its key and reused when the key recurs.

Growing ``tasks.<task>.episodes`` from N to 2N leaves episodes 0..N-1 as they were (they are
seeded per episode), and shard boundaries are multiples of the shard size, so every full
shard of the first run is a shard of the second. A stage asks the store for each shard's
key before computing it (:func:`run_with_store`) and computes only the shards it lacks.

Where: ``<root>/.outcome/shards/<stage>/<key>.zip`` (``$OUTCOME_SHARD_STORE``: another
folder, or ``off`` to neither read nor write one). DVC ignores the folder (``.dvcignore``)
and git too; removing it, whole or a stage's folder, only costs the next run its reuse.

The key (:func:`shard_key`) is a sha256 over everything that can change a shard's bytes
except its provenance: the stage, the params that reach the shard's work, the code version
(:func:`code_version`: the source files of the module that does the work and of every
project module it imports, and the installed Python and distributions), the shard's inputs
and its episode range. The stage passes what its shard work depends on; whatever it passes
is hashed by value (:func:`canonical`), an unknown type is an error, never a guess.

An entry is an uncompressed zip of the shard's files and ``index.json`` (the stage, the key
and each file's sha256). A stored shard is stamped with the provenance of the run that made
it; a stage re-stamps it with its own (:mod:`pipeline.restamp`), so a reused shard has the
bytes a fresh one would have. An entry that is not a zip, names another key or stage, or
holds a file whose sha256 is not its index's is rejected: the shard is computed again, the
entry replaced, and the stage summary names it. Entries are written to a temporary name
and renamed (:func:`pipeline.atomic.write_bytes_atomic`): a killed run leaves no entry that
looks whole, and two runs writing one key leave one of their (identical) entries.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import hashlib
import io
import json
import os
import sys
import zipfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pyarrow as pa
from rich.console import Console

from pipeline.atomic import write_bytes_atomic
from pipeline.code_deps import closure_files
from pipeline.locks import owner_of
from pipeline.runner import RunnerOptions, Shard, run_shards

R = TypeVar("R")
S = TypeVar("S", bound=Shard)

STORE_ENV = "OUTCOME_SHARD_STORE"  # another folder for the store, or "off"
STORE_DIR = Path(".outcome") / "shards"
INDEX = "index.json"
FORMAT = "outcome-factory shard store 1"
SOURCE_ROOT = Path(__file__).resolve().parents[1]  # the folder holding pipeline/, stages/, ...


def canonical(value: Any) -> Any:
    """``value`` as plain JSON data, the same for equal values in any process: pydantic models
    by their JSON dump, dataclasses by class name and fields, bytes and arrays by sha256.

    Raises:
        TypeError: A value of a type with no stable form here (named), rather than its repr.
    """
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return repr(value)  # exact, and NaN / inf survive
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return canonical(value.item())
    if isinstance(value, np.ndarray):
        return {"array": str(value.dtype), "shape": list(value.shape),
                "sha256": hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest()}
    if isinstance(value, (bytes, bytearray, memoryview)):
        return {"bytes": hashlib.sha256(bytes(value)).hexdigest()}
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, enum.Enum):
        return canonical(value.value)
    if hasattr(value, "model_dump"):  # a pydantic model
        return {"model": type(value).__name__, "fields": canonical(value.model_dump(mode="json"))}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"dataclass": type(value).__name__,
                "fields": {f.name: canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}}
    if isinstance(value, Mapping):
        return [[canonical(k), canonical(v)] for k, v in sorted(value.items(), key=lambda kv: repr(kv[0]))]
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted((canonical(v) for v in value), key=repr)
    raise TypeError(f"cannot key a shard on a {type(value).__qualname__} ({value!r:.60}); give its fields instead")


def digest(value: Any) -> str:
    """sha256 of ``value`` as JSON: plain data (table rows) through the C encoder, floats by
    their shortest exact form, everything else as :func:`canonical` makes it.

    Raises:
        TypeError: A value :func:`canonical` cannot hash.
    """
    try:
        text = json.dumps(value, sort_keys=True, separators=(",", ":"), default=canonical)
    except TypeError:  # a mapping with keys of mixed types, which JSON cannot sort
        text = json.dumps(canonical(value), separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@functools.cache
def environment_version() -> str:
    """sha256 of the Python version and every installed distribution's name and version."""
    dists = sorted({(d.metadata["Name"] or "").lower(): d.version for d in metadata.distributions()}.items())
    return digest({"python": sys.version, "distributions": dists})


@functools.cache
def code_version(module: str) -> str:
    """sha256 of the source files of ``module`` and of every project module it imports
    (:func:`pipeline.code_deps.closure_files`: their paths and bytes), and of
    :func:`environment_version`."""
    hashed = hashlib.sha256(environment_version().encode())
    for path in sorted(closure_files(SOURCE_ROOT, module)):
        hashed.update(str(path).encode() + b"\0" + (SOURCE_ROOT / path).read_bytes() + b"\0")
    return hashed.hexdigest()


def shard_key(stage: str, work_module: str, shard: Shard, **parts: Any) -> str:
    """The key of ``shard`` of ``stage``: its episode range, the code version of ``work_module``
    (the module of the function that makes it) and ``parts`` (params and inputs), hashed."""
    return digest({"format": FORMAT, "stage": stage, "code": code_version(work_module),
                   "shard": [shard.start, shard.stop], "parts": parts})


@dataclass
class ShardStore:
    """The stored shards of one stage, and what a run did with them.

    Attributes:
        folder: Where the stage's entries lie; None: no store (``$OUTCOME_SHARD_STORE=off``).
        stage: The stage (and the name of its folder).
        reused, computed: Shards of this run taken from the store and made anew.
        rejected: One line per entry found bad (its path and why), recomputed and replaced.
        unwritable: Why the store could not be written, once it could not (then it is not tried again).
    """

    folder: Path | None
    stage: str
    reused: int = 0
    computed: int = 0
    rejected: list[str] = field(default_factory=list)
    unwritable: str = ""

    @classmethod
    def of(cls, root: Path, stage: str) -> ShardStore:
        """The store of ``stage`` under the project ``root`` (or ``$OUTCOME_SHARD_STORE``)."""
        setting = os.environ.get(STORE_ENV, "").strip()
        if setting.lower() == "off":
            return cls(None, stage)
        base = Path(setting) if setting else Path(root) / STORE_DIR
        return cls(base / stage, stage)

    def path(self, key: str) -> Path:
        assert self.folder is not None
        return self.folder / f"{key}.zip"

    def load(self, key: str) -> dict[str, bytes] | None:
        """The files stored under ``key``, each checked against its sha256; None when there is no
        entry or it is bad (then it is removed and named in :attr:`rejected`)."""
        if self.folder is None:
            return None
        path = self.path(key)
        try:
            blob = path.read_bytes()
        except FileNotFoundError:
            return None
        try:
            files = _unpack(blob, self.stage, key)
        except ValueError as error:
            self.rejected.append(f"{path}: {error}; recomputed")
            path.unlink(missing_ok=True)
            return None
        return files

    def save(self, key: str, files: Mapping[str, bytes]) -> None:
        """Store ``files`` under ``key``, atomically (no-op without a store)."""
        if self.folder is None or self.unwritable:
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            write_bytes_atomic(self.path(key), _pack(files, self.stage, key))
        except OSError as error:  # a full or read-only store costs later runs their reuse, not this run
            self.unwritable = f"{self.folder}: not written ({error}); the next run recomputes these shards"

    def remove_leftovers(self) -> None:
        """Delete the temporary entries of runs that died while writing them."""
        if self.folder is None or not self.folder.is_dir():
            return
        for stale in self.folder.glob(".*.zip.tmp-*"):
            tag = stale.name.partition(".zip.tmp-")[2].rsplit("-", 1)[0]
            if not owner_of(tag).is_alive():
                stale.unlink(missing_ok=True)

    def summary(self) -> dict[str, Any]:
        """The lines a stage's summary gets: shards reused, computed and any entries rejected."""
        lines: dict[str, Any] = {"shards reused": self.reused, "shards computed": self.computed}
        if self.folder is None:
            lines["shard store"] = f"off (${STORE_ENV})"
        if self.unwritable:
            lines["shard store"] = self.unwritable
        for i, line in enumerate(self.rejected):
            lines[f"shard store rejected {i + 1}"] = line
        return lines


def _pack(files: Mapping[str, bytes], stage: str, key: str) -> bytes:
    index = {"format": FORMAT, "stage": stage, "key": key,
             "files": {name: hashlib.sha256(data).hexdigest() for name, data in sorted(files.items())}}
    sink = io.BytesIO()
    with zipfile.ZipFile(sink, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, data in sorted(files.items()):
            archive.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), data)
        archive.writestr(zipfile.ZipInfo(INDEX, date_time=(1980, 1, 1, 0, 0, 0)), json.dumps(index, indent=1) + "\n")
    return sink.getvalue()


def _unpack(blob: bytes, stage: str, key: str) -> dict[str, bytes]:
    """The files of an entry; a ValueError saying what is wrong with it."""
    try:
        with zipfile.ZipFile(io.BytesIO(blob)) as archive:
            index = json.loads(archive.read(INDEX))
            if not isinstance(index, dict) or index.get("format") != FORMAT:
                raise ValueError(f"not a shard store entry ({INDEX} lacks format {FORMAT!r})")
            if (index.get("stage"), index.get("key")) != (stage, key):
                raise ValueError(f"a foreign entry: made for stage {index.get('stage')!r} key "
                                 f"{str(index.get('key'))[:12]}, not this one")
            names = sorted(n for n in archive.namelist() if n != INDEX)
            if names != sorted(index.get("files", {})):
                raise ValueError(f"holds the files {names}, its index lists {sorted(index.get('files', {}))}")
            files = {name: archive.read(name) for name in names}
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError, OSError) as error:
        raise ValueError(f"not a readable shard store entry ({type(error).__name__}: {error})") from None
    for name, data in files.items():
        found = hashlib.sha256(data).hexdigest()
        if found != index["files"][name]:
            raise ValueError(f"its file {name} has sha256 {found[:12]}, its index says {index['files'][name][:12]}")
    return files


def table_bytes(table: pa.Table) -> bytes:
    """``table`` (schema, metadata and all) as an Arrow IPC stream, for a store entry."""
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return sink.getvalue().to_pybytes()


def bytes_table(data: bytes) -> pa.Table:
    """The table :func:`table_bytes` wrote."""
    return pa.ipc.open_stream(pa.BufferReader(data)).read_all()


def run_with_store(
    work: Callable[[S], R],
    shards: Sequence[S],
    keys: Mapping[int, str],
    store: ShardStore,
    pack: Callable[[R], dict[str, bytes]],
    unpack: Callable[[dict[str, bytes]], R],
    runner: RunnerOptions,
    description: str,
    console: Console | None = None,
) -> Iterator[tuple[S, R]]:
    """``(shard, result)`` of every shard, as :func:`pipeline.runner.run_shards` gives them: the
    stored ones first (``unpack`` of the entry under ``keys[shard.index]``), then the others as
    they are computed by ``work``, each stored (``pack``) before it is yielded.

    ``unpack(pack(result))`` must equal ``result`` with the present run's provenance: a stage
    re-stamps stored files there. Counts go to ``store``'s ``reused`` and ``computed``.
    """
    store.remove_leftovers()
    missing = []
    for shard in shards:
        files = store.load(keys[shard.index])
        if files is None:
            missing.append(shard)
            continue
        try:
            result = unpack(files)
        except Exception as error:  # noqa: BLE001 - an entry that does not unpack is recomputed, never reused
            store.rejected.append(f"{store.path(keys[shard.index])}: does not unpack ({type(error).__name__}: "
                                  f"{error}); recomputed")
            missing.append(shard)
            continue
        store.reused += 1
        yield shard, result
    if not missing:  # no cluster to start
        return
    for shard, result in run_shards(work, missing, runner, description, console):
        store.save(keys[shard.index], pack(result))
        store.computed += 1
        yield shard, result
