"""Folder manifests: what a complete artefact folder holds, checked before anyone reads it.

Every folder a stage writes as a whole (:func:`pipeline.atomic.staged_dir`) gets a
``MANIFEST.json``, written last and atomically inside the folder before the folder is
renamed into place. It lists every file (relative path, size in bytes, sha256, and for
artefacts the schema and the row or message count) and, where the stage knows it, the
episodes the folder covers. Readers open a folder through :func:`folder_manifest`, which
fails, naming the file, when a listed file is missing, when an unlisted one has appeared
or when a file's size differs; :meth:`Manifest.check_digest` compares the sha256 of bytes
a reader has read, and :meth:`Manifest.verify` hashes every file (``outcome verify``).

A folder inside a staged folder (``suite/depth/<family>``) is covered by the manifest of
the staged folder above it. Hidden files (``.name``) are temporaries and never listed.
The manifest is a function of the files' bytes only, so a dataset stays the same bytes
whatever the worker count.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
from mcap.reader import make_reader

from pipeline.errors import SchemaError
from pipeline.mcap_io import read_mcap_provenance
from pipeline.provenance import METADATA_KEY, Provenance

MANIFEST_NAME = "MANIFEST.json"
MANIFEST_FORMAT = 1
_SEARCH_UP = 3  # how many folders above a folder may hold its manifest (suite/preprocessed/<family>)


def sha256_file(path: Path) -> str:
    """sha256 of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _artefact_facts(path: Path) -> dict[str, Any]:
    """Schema and row or message count of a Parquet or MCAP artefact (empty for other files)."""
    if path.suffix == ".parquet":
        meta = pq.read_metadata(path)
        stamp = (meta.metadata or {}).get(METADATA_KEY.encode())
        facts: dict[str, Any] = {"rows": meta.num_rows}
        if stamp is not None:
            try:
                provenance = Provenance.from_json(stamp.decode())
            except (SchemaError, UnicodeDecodeError) as error:
                raise SchemaError(f"{path}: {error}") from None
            facts["schema"] = f"{provenance.schema}@{provenance.schema_version}"
        return facts
    if path.suffix == ".mcap":
        with open(path, "rb") as handle:
            summary = make_reader(handle).get_summary()
        provenance = read_mcap_provenance(path)
        messages = summary.statistics.message_count if summary and summary.statistics else None
        return {"messages": messages, "schema": f"{provenance.schema}@{provenance.schema_version}"}
    return {}


def _listed_files(folder: Path) -> list[Path]:
    """Every non-hidden file under ``folder`` (hidden folders skipped too), sorted, the manifest excepted."""
    files = []
    for path in folder.rglob("*"):
        relative = path.relative_to(folder)
        if any(part.startswith(".") for part in relative.parts) or not path.is_file():
            continue
        if relative.as_posix() != MANIFEST_NAME:
            files.append(path)
    return sorted(files, key=lambda p: p.relative_to(folder).as_posix())


def build_manifest(folder: Path, episodes: Sequence[int] | None = None) -> dict[str, Any]:
    """The manifest of ``folder`` as it is now (its files hashed), covering ``episodes`` if given."""
    folder = Path(folder)
    files = {}
    for path in _listed_files(folder):
        files[path.relative_to(folder).as_posix()] = {"size": path.stat().st_size, "sha256": sha256_file(path),
                                                      **_artefact_facts(path)}
    manifest: dict[str, Any] = {"format": MANIFEST_FORMAT, "files": files}
    if episodes is not None:
        ordered = sorted(int(e) for e in episodes)
        manifest["episodes"] = {"count": len(ordered), "first": ordered[0] if ordered else None,
                                "last": ordered[-1] if ordered else None}
    return manifest


def _rerun_hint(folder: Path) -> str:
    return f"rebuild it (dvc repro, or the stage that writes {folder}); 'outcome verify {folder}' lists every problem"


@dataclass(frozen=True)
class Manifest:
    """A folder's manifest, seen from ``scope`` (the folder a reader opens, at or below ``folder``)."""

    folder: Path  # the folder holding MANIFEST.json
    scope: Path  # the folder being read
    entries: dict[str, dict[str, Any]]  # relative to ``folder``
    episodes: dict[str, Any] | None = None

    @property
    def path(self) -> Path:
        return self.folder / MANIFEST_NAME

    def _in_scope(self) -> dict[str, dict[str, Any]]:
        prefix = self.scope.relative_to(self.folder).as_posix()
        if prefix == ".":
            return dict(self.entries)
        return {name: entry for name, entry in self.entries.items() if name.startswith(prefix + "/")}

    def files(self, pattern: str = "*") -> list[Path]:
        """The listed files of the scope whose name (within the scope) matches ``pattern``, sorted."""
        scoped = self.scope.relative_to(self.folder).as_posix()
        names = []
        for name in self._in_scope():
            within = name if scoped == "." else name[len(scoped) + 1:]
            if fnmatch.fnmatchcase(within, pattern):
                names.append(name)
        return [self.folder / name for name in sorted(names)]

    def entry(self, path: Path) -> dict[str, Any]:
        """The manifest's entry of ``path``; a file it does not list is a SchemaError."""
        name = Path(path).relative_to(self.folder).as_posix()
        if name not in self.entries:
            raise SchemaError(f"{path}: not listed in {self.path}; the folder holds a file that its stage did not "
                              f"write ({_rerun_hint(self.folder)})")
        return self.entries[name]

    def check_digest(self, path: Path, sha256: str) -> None:
        """Fail, naming ``path``, when bytes read from it have another sha256 than the manifest's."""
        if self.entry(path)["sha256"] != sha256:
            raise SchemaError(f"{path}: its contents changed since it was written (sha256 differs from {self.path}); "
                              f"{_rerun_hint(self.folder)}")

    def find_problems(self, hashed: bool | Iterable[Path] = False) -> list[str]:
        """Every missing, extra or changed file of the scope, one message each.

        Sizes are compared for every file; sha256 for every file when ``hashed`` is True, or
        for the files ``hashed`` names.
        """
        expected = self._in_scope()
        to_hash = (set(expected) if hashed is True else
                   {Path(p).relative_to(self.folder).as_posix() for p in hashed} if hashed else set())
        problems = []
        present = {p.relative_to(self.folder).as_posix() for p in _listed_files(self.scope)}
        for name, entry in sorted(expected.items()):
            path = self.folder / name
            if name not in present:
                problems.append(f"{path}: missing (listed in {self.path})")
                continue
            size = path.stat().st_size
            if size != entry["size"]:
                problems.append(f"{path}: {size} bytes, {entry['size']} in {self.path}")
            elif name in to_hash and sha256_file(path) != entry["sha256"]:
                problems.append(f"{path}: contents changed (sha256 differs from {self.path})")
        for name in sorted(present - set(expected) - {MANIFEST_NAME}):
            problems.append(f"{self.folder / name}: not listed in {self.path} (a file its stage did not write)")
        return problems

    def check(self, hashed: bool | Iterable[Path] = False) -> Manifest:
        """Fail with every problem :meth:`find_problems` finds, naming each file; return self."""
        problems = self.find_problems(hashed)
        if problems:
            shown = problems[:10] + ([f"... and {len(problems) - 10} more"] if len(problems) > 10 else [])
            raise SchemaError(f"{self.scope}: incomplete or changed artefact folder:\n  " + "\n  ".join(shown) +
                              f"\n{_rerun_hint(self.folder)}")
        return self


def find_manifest_folder(folder: Path) -> Path | None:
    """The folder at or up to three levels above ``folder`` that holds a manifest, or None."""
    folder = Path(folder)
    for candidate in (folder, *folder.parents[:_SEARCH_UP]):
        if (candidate / MANIFEST_NAME).is_file():
            return candidate
    return None


def load_manifest(folder: Path) -> Manifest:
    """The manifest covering ``folder``, unchecked; a folder without one is a SchemaError."""
    folder = Path(folder)
    if not folder.is_dir():
        raise SchemaError(f"{folder}: not found; run the stage that writes it first")
    holder = find_manifest_folder(folder)
    if holder is None:
        raise SchemaError(f"{folder}: no {MANIFEST_NAME}; the folder is incomplete or was written by an older "
                          f"version of the pipeline; {_rerun_hint(folder)}")
    path = holder / MANIFEST_NAME
    try:
        data = json.loads(path.read_text())
        entries = data["files"]
        if data.get("format") != MANIFEST_FORMAT or not isinstance(entries, dict):
            raise ValueError(f"format {data.get('format')!r}, expected {MANIFEST_FORMAT}")
        for name, entry in entries.items():
            if not isinstance(entry, dict) or not isinstance(entry.get("size"), int) or not isinstance(entry.get("sha256"), str):
                raise ValueError(f"entry {name!r} has no size and sha256")
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise SchemaError(f"{path}: not a readable manifest ({error}); {_rerun_hint(holder)}") from None
    return Manifest(holder, folder, entries, data.get("episodes"))


def folder_manifest(folder: Path, hashed: bool | Iterable[Path] = False) -> Manifest:
    """The manifest covering ``folder``, checked (every file present, none extra, sizes equal;
    sha256 too for ``hashed``, as in :meth:`Manifest.find_problems`)."""
    return load_manifest(folder).check(hashed)


def check_listed_file(path: Path, hashed: bool = False) -> None:
    """When ``path`` lies in a folder with a manifest, check that whole folder (every listed
    file present, none extra, sizes equal) and ``path``'s sha256 too when ``hashed``; a file
    outside such folders passes.

    Raises:
        SchemaError: A problem, naming the file.
    """
    path = Path(path)
    holder = find_manifest_folder(path.parent)
    if holder is None:
        return
    manifest = load_manifest(holder)
    manifest.entry(path)
    manifest.check([path] if hashed else False)
