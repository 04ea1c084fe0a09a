"""Files a shard reads, shipped from the submitting process to the workers that run it.

A dask worker of an external cluster shares no file system with the submitting process:
it may run on another machine, in an empty working directory, without a checkout of the
project. The folders a stage's shards read (a task's YCB ``assets_dir``) therefore travel
with the stage: the submitting process reads them into a :class:`Bundle` (the files that
match the folder's patterns, with their bytes and one sha256 over all of them), the runner
sends each bundle to the cluster once, and a worker writes it into a folder named by its
digest under its temporary directory (:func:`materialise`), once per digest and machine.
While a shard runs, :func:`localised` maps a path of the submitting side that lies inside a
shipped folder to the same file in that copy; every other path is left as it is.

The copy holds exactly the submitted bytes, so a shard reads the same files wherever it
runs, and caches keyed by the localised folder tell different asset versions apart.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from pipeline.errors import InputError

MAX_BUNDLE_BYTES = 256 * 2**20  # a folder larger than this is a mistake in its patterns, not a shard's input
FILES_DIR = "outcome-factory-files"  # under the worker's temporary directory


@dataclass(frozen=True)
class ShippedFolder:
    """A folder of the submitting side that shards read, and which of its files they need.

    Attributes:
        folder: the folder, absolute, as the submitting process names it (symbolic links
            not resolved: a worker maps the paths it is given by this name).
        patterns: glob patterns relative to ``folder`` (e.g. ``*/meta.json``); the files that
            match any of them are shipped.
    """

    folder: Path
    patterns: tuple[str, ...]


@dataclass(frozen=True)
class Bundle:
    """The files of one :class:`ShippedFolder`: relative POSIX paths and their bytes."""

    folder: str
    digest: str
    files: tuple[tuple[str, bytes], ...]

    @property
    def size(self) -> int:
        return sum(len(data) for _, data in self.files)


def bundle(shipped: ShippedFolder) -> Bundle:
    """Read the files of ``shipped`` (sorted by path) and their digest.

    Raises:
        InputError: The folder is missing, no file matches, or the files exceed
            :data:`MAX_BUNDLE_BYTES`; the message names the folder.
    """
    folder = shipped.folder
    if not folder.is_absolute() or not folder.is_dir():
        raise InputError(f"{folder}: a folder the shards read does not exist on the submitting side")
    paths = sorted({p for pattern in shipped.patterns for p in folder.glob(pattern) if p.is_file()})
    if not paths:
        raise InputError(f"{folder}: no file matches {', '.join(shipped.patterns)}; nothing to ship to the workers")
    digest = hashlib.sha256()
    files, size = [], 0
    for path in paths:
        name = path.relative_to(folder).as_posix()
        data = path.read_bytes()
        size += len(data)
        if size > MAX_BUNDLE_BYTES:
            raise InputError(f"{folder}: the files matching {', '.join(shipped.patterns)} exceed "
                             f"{MAX_BUNDLE_BYTES // 2**20} MB; ship a smaller folder")
        digest.update(name.encode() + b"\0" + len(data).to_bytes(8, "little") + data)
        files.append((name, data))
    return Bundle(str(folder), digest.hexdigest(), tuple(files))


def bundles(folders: Sequence[ShippedFolder]) -> tuple[Bundle, ...]:
    """:func:`bundle` of every folder, each folder once."""
    seen: dict[Path, ShippedFolder] = {}
    for shipped in folders:
        seen.setdefault(shipped.folder, shipped)
    return tuple(bundle(shipped) for shipped in seen.values())


def materialise(shipped: Bundle) -> Path:
    """The folder on this machine holding ``shipped``'s files, written on first use.

    Written under a temporary name and renamed into place, so a folder named by a digest is
    always whole; a folder already there (another worker on this machine) is reused.
    """
    home = Path(tempfile.gettempdir()) / FILES_DIR
    final = home / shipped.digest
    if final.is_dir():
        return final
    home.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=f".{shipped.digest[:16]}-", dir=home))
    try:
        for name, data in shipped.files:
            relative = PurePosixPath(name)
            if relative.is_absolute() or ".." in relative.parts:
                raise InputError(f"shipped file {name!r}: not a path inside its folder")
            target = partial.joinpath(*relative.parts)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        try:
            os.rename(partial, final)
        except OSError:
            if not final.is_dir():
                raise
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    return final


_LOCAL: ContextVar[tuple[tuple[Path, Path], ...]] = ContextVar("shipped_folders", default=())


@contextlib.contextmanager
def shipped_to_here(shipped: Sequence[Bundle]) -> Iterator[None]:
    """Run the block with ``shipped``'s folders materialised here and :func:`localised` mapping to them."""
    token = _LOCAL.set(tuple((Path(b.folder), materialise(b)) for b in shipped))
    try:
        yield
    finally:
        _LOCAL.reset(token)


def localised(path: Path) -> Path:
    """``path`` (absolute, as the submitting side sees it) on this machine: inside a shipped
    folder, the same file in that folder's copy; otherwise ``path`` itself."""
    for folder, local in _LOCAL.get():
        if path == folder or path.is_relative_to(folder):
            return local / path.relative_to(folder)
    return path
