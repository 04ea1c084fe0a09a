"""Files and folders that appear whole or not at all.

Writes go to a temporary name in the destination folder and are renamed into place, so
a reader never meets a half-written file. A stage that writes a folder of several files
builds it under a hidden ``.NAME.partial-*`` folder, writes its manifest
(:mod:`pipeline.manifest`) last, and renames the whole folder at the end (:func:`staged_dir`);
after a ``kill -9`` only the hidden folder remains, which no reader opens and a later run
removes once its owner is dead (:mod:`pipeline.locks`). An old folder is renamed aside
before the new one is renamed in, and removed only then, so a failure at any point leaves
the old or the new folder in place, whole.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import uuid
from collections.abc import Iterator, Sequence
from pathlib import Path

from pipeline.locks import output_lock, owner_of, owner_tag
from pipeline.manifest import MANIFEST_NAME, build_manifest

_LEFTOVER_KINDS = ("partial", "tmp", "old")


def _sibling(path: Path, kind: str) -> Path:
    """A hidden name beside ``path`` for a temporary of this process: ``.NAME.KIND-PID@HOST-RANDOM``."""
    return path.parent / f".{path.name}.{kind}-{owner_tag()}-{uuid.uuid4().hex[:8]}"


def _temporary_sibling(path: Path) -> Path:
    return _sibling(path, "tmp")


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary_sibling(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as error:
        if error.filename is None:  # a failed write (a full disk) names no file: name the one being written
            raise OSError(error.errno, error.strerror, str(path)) from error
        raise
    finally:
        if tmp.exists():
            tmp.unlink()


def remove_stale_partials(final: Path) -> None:
    """Delete leftovers of interrupted runs that would have produced ``final``, those whose
    owner (the PID and host in their names) is dead; a live writer's are left alone."""
    for kind in _LEFTOVER_KINDS:
        for stale in final.parent.glob(f".{final.name}.{kind}-*"):
            tag = stale.name[len(f".{final.name}.{kind}-"):].rsplit("-", 1)[0]
            if owner_of(tag).is_alive():
                continue
            if stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
            else:
                stale.unlink(missing_ok=True)


@contextlib.contextmanager
def staged_dir(final: Path, episodes: Sequence[int] | None = None) -> Iterator[Path]:
    """Yield an empty hidden folder; on success its manifest is written (covering
    ``episodes`` when given) and it replaces ``final`` as a whole.

    The run holds ``final``'s lock throughout (:func:`pipeline.locks.output_lock`), so a
    second writer of ``final`` fails at once naming this one.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    with output_lock(final):
        remove_stale_partials(final)
        partial = _sibling(final, "partial")
        partial.mkdir()
        try:
            yield partial
            write_manifest(partial, episodes)
            _replace_dir(partial, final)
        finally:
            if partial.exists():
                shutil.rmtree(partial, ignore_errors=True)


def _replace_dir(new: Path, final: Path) -> None:
    """Rename ``new`` onto ``final``: an old ``final`` is renamed aside first and removed last."""
    if not final.exists():
        os.replace(new, final)
        return
    aside = _sibling(final, "old")
    os.replace(final, aside)
    try:
        os.replace(new, final)
    except BaseException:
        os.replace(aside, final)
        raise
    shutil.rmtree(aside, ignore_errors=True)  # what cannot be removed now, a later run removes


def write_manifest(folder: Path, episodes: Sequence[int] | None = None) -> Path:
    """Write ``folder/MANIFEST.json`` (:mod:`pipeline.manifest`) listing its files as they are now.

    A manifest in a subfolder (a staged folder built inside this one) is removed first: the
    new one covers the subfolder too, files added to it since included.
    """
    folder = Path(folder)
    for nested in folder.rglob(MANIFEST_NAME):
        if nested.parent != folder:
            nested.unlink()
    manifest = build_manifest(folder, episodes)
    return write_bytes_atomic(folder / MANIFEST_NAME, (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode())


def write_bytes_atomic(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary name."""
    with atomic_path(Path(path)) as tmp:
        tmp.write_bytes(data)
    return Path(path)
