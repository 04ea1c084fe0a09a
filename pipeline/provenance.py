"""Provenance stamped into every artefact: what made it, from what, with which params."""

from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from dataclasses import MISSING, asdict, dataclass, field
from importlib import metadata
from pathlib import Path

from pipeline.errors import SchemaError

PACKAGE = "outcome-factory"
METADATA_KEY = "outcome_factory"  # Parquet key-value metadata key / MCAP metadata record name


@functools.cache
def package_version() -> str:
    """The installed distribution's version ("unknown" when run from a bare source tree)."""
    try:
        return metadata.version(PACKAGE)
    except metadata.PackageNotFoundError:
        return "unknown"


@functools.cache
def git_revision() -> str:
    """The source tree's git commit, with "-dirty" when it has uncommitted changes."""
    source = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=source, capture_output=True, text=True, check=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=source, capture_output=True, text=True, check=True, timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{rev}-dirty" if dirty else rev


def file_digest(path: Path) -> str:
    """sha256 of a file's bytes, or of a directory's files (relative names and bytes, sorted)."""
    path = Path(path)
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(str(file.relative_to(path)).encode() + b"\0")
        with open(file, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


@dataclass(frozen=True)
class Provenance:
    """Who made an artefact: schema, stage, code version, params and inputs."""

    schema: str
    schema_version: int
    stage: str
    params_hash: str
    inputs: dict[str, str] = field(default_factory=dict)  # input path -> sha256
    package_version: str = field(default_factory=package_version)
    git_revision: str = field(default_factory=git_revision)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "Provenance":
        """The provenance in ``text``; a :class:`SchemaError` saying what is wrong (callers prefix the file)."""
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise SchemaError(f"provenance is not valid JSON ({error})") from None
        if not isinstance(data, dict):
            raise SchemaError(f"provenance is not a JSON object but {type(data).__name__}")
        fields = cls.__dataclass_fields__.values()
        missing = [f.name for f in fields if f.name not in data and f.default is MISSING and f.default_factory is MISSING]
        if missing:
            raise SchemaError(f"provenance lacks {', '.join(map(repr, missing))}; not an artefact of this pipeline")
        types = {"schema": (str, "a string"), "schema_version": (int, "an integer"), "stage": (str, "a string"),
                 "params_hash": (str, "a string"), "inputs": (dict, "a mapping of path to sha256"),
                 "package_version": (str, "a string"), "git_revision": (str, "a string")}
        for name, (kind, expected) in types.items():
            if name in data and (not isinstance(data[name], kind) or isinstance(data[name], bool)):
                raise SchemaError(f"provenance {name!r} is {data[name]!r}, expected {expected}")
        return cls(**{k: data[k] for k in cls.__dataclass_fields__ if k in data})

    def for_schema(self, name: str, version: int) -> "Provenance":
        """The same provenance stamped for another schema (one stage, several tables)."""
        return Provenance(name, version, self.stage, self.params_hash, dict(self.inputs),
                          self.package_version, self.git_revision)
