"""``outcome verify PATH|--all``: every byte of the artefacts read and checked, one line per problem.

For each artefact folder (a folder with a ``MANIFEST.json``, :mod:`pipeline.manifest`):
every listed file present, no unlisted file, sizes and sha256 equal. A folder that a stage
writes whole but that has no manifest is a problem too. For each Parquet file: its
provenance readable and every data page decoded with its CRC checked. For each MCAP file:
every record read, with the chunk and data-section CRCs checked, and a summary section
present. For each artefact's provenance: every recorded input still on disk with the
recorded sha256 (the provenance chain); for each checkpoint (``model.pt``), the same of the
data it was trained on. Exit status 1 when any problem is found.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow.parquet as pq
from rich.console import Console
from rich.progress import BarColumn, DownloadColumn, Progress, TextColumn, TimeRemainingColumn
from rich.text import Text

from cli.run import runs_on
from pipeline.artefacts import read_provenance
from pipeline.errors import FactoryError, SchemaError
from pipeline.manifest import MANIFEST_NAME, find_manifest_folder, load_manifest
from pipeline.provenance import file_digest
from stages.catalogue import STAGES

ARTEFACT_SUFFIXES = (".parquet", ".mcap", ".pt")
TOP_FOLDERS = ("datasets", "models")  # what --all covers, under the project root


@dataclass
class Findings:
    """What a verification run found."""

    files: int = 0
    bytes: int = 0
    folders: int = 0
    problems: list[str] = field(default_factory=list)


def staged_folders(root: Path) -> set[Path]:
    """The folders under ``root`` that some stage writes whole (and so must hold a manifest):
    the folder outputs of every stage declaration, for every task they run on."""
    folders = set()
    for spec in (STAGES.get(name) for name in STAGES):
        for dvc in spec.dvc:
            tasks = [dvc.task] if dvc.task else runs_on(spec) if dvc.over == "placement" else [None]
            for out in dvc.outs:
                if "{variant}" in out.path or Path(out.path).suffix:
                    continue  # models are files; a path with a suffix is a file
                for task in tasks:
                    folders.add(root / out.path.format(task=task))
    return folders


def _artefacts(target: Path) -> list[Path]:
    if target.is_file():
        return [target]
    return sorted(p for p in target.rglob("*") if p.is_file() and p.suffix in ARTEFACT_SUFFIXES
                  and not any(part.startswith(".") for part in p.relative_to(target).parts))


def _check_parquet(path: Path) -> None:
    read_provenance(path)
    handle = pq.ParquetFile(path, page_checksum_verification=True)
    for group in range(handle.num_row_groups):
        handle.read_row_group(group)


def _check_mcap(path: Path) -> None:
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader

    read_provenance(path)
    with open(path, "rb") as handle:
        for _ in StreamReader(handle, validate_crcs=True).records:
            pass
    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
    if summary is None or summary.statistics is None:
        raise SchemaError("no summary section (was it written completely?)")


def _recorded_inputs(path: Path) -> dict[str, str]:
    """The inputs (path under the root -> sha256) an artefact or a checkpoint records."""
    if path.suffix != ".pt":
        return read_provenance(path).inputs
    import torch

    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict):
        raise SchemaError("not an outcome-factory checkpoint")
    return dict(payload.get("data") or {})


def _check_provenance(path: Path, root: Path, digest) -> Iterator[str]:
    for name, recorded in sorted(_recorded_inputs(path).items()):
        source = root / name
        if not source.exists():
            yield f"{path}: its input {name} is gone (rebuild {path.name}'s stage, or its inputs)"
        elif digest(source) != recorded:
            yield f"{path}: its input {name} changed after it was made from it (rebuild {path.name}'s stage)"


def verify(targets: list[Path], root: Path, console: Console) -> Findings:
    """Check every artefact under ``targets`` (files or folders); the problems found, one line each."""
    findings = Findings()
    digest = functools.cache(file_digest)
    manifests: dict[Path, Path] = {}  # manifest folder -> the scope to check
    artefacts: list[Path] = []
    expected = staged_folders(root)
    for target in targets:
        target = Path(target)
        if not target.exists():
            findings.problems.append(f"{target}: no such file or folder")
            continue
        holder = find_manifest_folder(target if target.is_dir() else target.parent)
        if holder is not None:
            manifests.setdefault(holder, target if target.is_dir() else holder)
        if target.is_dir():
            for found in target.rglob(MANIFEST_NAME):
                if not any(part.startswith(".") for part in found.relative_to(target).parts):
                    manifests.setdefault(found.parent, found.parent)
            for folder in sorted(expected):
                inside = folder == target or target in folder.parents
                if inside and folder.is_dir() and find_manifest_folder(folder) is None:
                    findings.problems.append(f"{folder}: no {MANIFEST_NAME}; incomplete, or written by an older "
                                             "version (rebuild it)")
        artefacts += _artefacts(target)
    for holder, scope in sorted(manifests.items()):
        findings.folders += 1
        try:
            manifest = load_manifest(scope)
        except FactoryError as error:
            findings.problems.append(str(error))
            continue
        findings.problems += manifest.find_problems(hashed=True)
    total = sum(p.stat().st_size for p in artefacts)
    with Progress(TextColumn("verify"), BarColumn(), DownloadColumn(), TimeRemainingColumn(), console=console,
                  transient=True) as progress:
        bar = progress.add_task("verify", total=total)
        for path in dict.fromkeys(artefacts):
            findings.files += 1
            findings.bytes += path.stat().st_size
            try:
                if path.suffix != ".pt":
                    (_check_mcap if path.suffix == ".mcap" else _check_parquet)(path)
                findings.problems += list(_check_provenance(path, root, digest))
            except Exception as error:  # noqa: BLE001 - every way a file can be damaged is reported, one line each
                reason = str(error).removeprefix(f"{path}: ")
                findings.problems.append(f"{path}: unreadable or corrupt ({type(error).__name__}: {reason})")
            progress.advance(bar, path.stat().st_size)
    return findings


def verify_command(paths: list[Path], all_: bool, root: Path, out: Console, console: Console) -> int:
    """Print one line per problem and a summary; 1 when any problem was found, else 0."""
    if all_ == bool(paths):
        raise FactoryError("outcome verify takes PATH ... or --all (every artefact under ROOT/datasets and ROOT/models)")
    targets = [root / top for top in TOP_FOLDERS if (root / top).is_dir()] if all_ else list(paths)
    if all_ and not targets:
        raise FactoryError(f"{root}: no datasets/ or models/ folder to verify; run 'dvc repro' first")
    findings = verify(targets, root, console)
    for problem in findings.problems:
        out.print(Text(problem), soft_wrap=True)
    size = f"{findings.bytes / 1e9:.2f} GB" if findings.bytes >= 1e8 else f"{findings.bytes / 1e6:.1f} MB"
    verdict = "no problems" if not findings.problems else f"{len(findings.problems)} problem(s)"
    console.print(Text(f"verified {findings.files} artefacts ({size}) and {findings.folders} manifests: {verdict}"))
    return 1 if findings.problems else 0
