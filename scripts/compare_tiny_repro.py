"""Run the tiny ``dvc repro`` of the test suite at two revisions and compare every artefact byte.

Each side is a copy of the project's files at a git revision (or of the working tree,
``WORKTREE``), with the tiny ``params.yaml`` of that side's own ``tests/conftest.py`` and the
settings of ``tests/test_dvc_pipeline.py``. Both run ``dvc repro`` at the same time, each
importing its own code (``PYTHONPATH``), stages in-process (``OUTCOME_WORKERS=0``). Then
every file under ``datasets/`` and ``models/`` is compared byte for byte.

    python scripts/compare_tiny_repro.py --before HEAD~3 --after WORKTREE
    python scripts/compare_tiny_repro.py --before HEAD --after HEAD      # what differs run to run

A file that differs is described: for Parquet whether the data or only the key-value
metadata (provenance) differ and which provenance fields, for MCAP the messages and the
metadata, for a checkpoint the weights and the entries, for JSON the keys whose values
differ. ``--ignore-timing`` leaves out what measures the machine rather than the data (the
training speed and single-image inference times in checkpoints, ``metrics.json`` and the
model cards). The last line of output is one JSON object: files compared, identical
(``same_bytes`` of them byte for byte, the rest but for their timings), differing, and the
differing paths. The exit status is 1 when a file differs, else 0.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import io
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WORKTREE = "WORKTREE"
TINY = """
import sys, yaml
from pathlib import Path
sys.path.insert(0, ".")
from tests.conftest import write_params
root = Path(".")
write_params(root)
params = yaml.safe_load((root / "params.yaml").read_text())
params["labels"]["orphans"] = "warn"
params["modes"]["min_samples"] = [5, 10]
for task in params["tasks"].values():  # the copy's own assets, by a path that is the same on both sides
    if "assets_dir" in task:
        task["assets_dir"] = "assets/ycb"
(root / "params.yaml").write_text(yaml.safe_dump(params))
"""
# Figures of the machine, not of the data: timed inferences and training speed.
TIMING_KEYS = ("inference_ms", "images_per_s")
TIMING_LINES = (" ms per image", " images/s")


def export(revision: str, dest: Path) -> None:
    """The project's files at ``revision`` (or the working tree) into ``dest``."""
    dest.mkdir(parents=True)
    if revision == WORKTREE:
        listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO, check=True,
                                capture_output=True).stdout.decode().split("\0")
        for name in filter(None, listed):
            source = REPO / name
            if source.is_file():
                (dest / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, dest / name)
    else:
        archive = subprocess.run(["git", "archive", "--format=tar", revision], cwd=REPO, check=True,
                                 capture_output=True).stdout
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(dest, filter="data")
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)


def outcome_shim(root: Path) -> Path:
    """A folder holding an ``outcome`` command that runs ``root``'s own entry point (its pyproject.toml)."""
    import tomllib

    entry = tomllib.loads((root / "pyproject.toml").read_text())["project"]["scripts"]["outcome"]
    module, function = entry.split(":")
    folder = root / ".compare-bin"
    folder.mkdir(exist_ok=True)
    shim = folder / "outcome"
    shim.write_text(f"#!{sys.executable}\nimport sys\nfrom {module} import {function}\nsys.exit({function}())\n")
    shim.chmod(0o755)
    return folder


def repro(root: Path) -> subprocess.CompletedProcess:
    """The tiny ``dvc repro`` in ``root``, with ``root``'s own code and ``outcome`` command."""
    bin_dir = Path(sys.executable).parent
    path = os.pathsep.join([str(outcome_shim(root)), str(bin_dir), os.environ["PATH"]])
    env = {**os.environ, "PATH": path, "DVC_NO_ANALYTICS": "1", "OUTCOME_WORKERS": "0", "PYTHONPATH": str(root)}
    tiny = subprocess.run([sys.executable, "-c", TINY], cwd=root, env=env, capture_output=True, text=True)
    if tiny.returncode != 0:
        return tiny
    return subprocess.run([str(bin_dir / "dvc"), "repro"], cwd=root, env=env, capture_output=True, text=True)


def artefacts(root: Path) -> dict[str, Path]:
    return {str(p.relative_to(root)): p for top in ("datasets", "models") if (root / top).is_dir()
            for p in sorted((root / top).rglob("*")) if p.is_file()}


def _drop_timing(value):
    if isinstance(value, dict):
        return {k: _drop_timing(v) for k, v in value.items() if not any(t in k for t in TIMING_KEYS)}
    if isinstance(value, list):
        return [_drop_timing(v) for v in value]
    return value


def _digest(table) -> str:
    """sha256 of a table's data (names, types, values bit for bit: NaN equals NaN), not its metadata."""
    import hashlib

    import pyarrow as pa

    sink = pa.BufferOutputStream()
    table = table.replace_schema_metadata(None)
    with pa.ipc.new_stream(sink, table.schema) as writer:
        for batch in table.combine_chunks().to_batches():
            writer.write_batch(batch)
    return hashlib.sha256(sink.getvalue().to_pybytes()).hexdigest()


def _provenance_fields(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def _parquet(a: Path, b: Path) -> str:
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(a), pq.read_table(b)
    data = "equal" if _digest(ta) == _digest(tb) else "DIFFERS"
    ma, mb = ta.schema.metadata or {}, tb.schema.metadata or {}
    fields = []
    for key in sorted(set(ma) | set(mb)):
        if ma.get(key) != mb.get(key):
            try:
                fields += _provenance_fields(json.loads(ma.get(key, b"{}")), json.loads(mb.get(key, b"{}")))
            except json.JSONDecodeError:
                fields.append(key.decode())
    return f"parquet: data {data}; provenance fields differing: {fields}"


def _mcap(a: Path, b: Path) -> str:
    from mcap.reader import make_reader

    def read(path: Path):
        with open(path, "rb") as handle:
            reader = make_reader(handle)
            messages = [(c.topic, s.name, m.log_time, m.publish_time, m.data)
                        for s, c, m in reader.iter_messages(log_time_order=False)]
            metadata = {r.name: dict(r.metadata) for r in reader.iter_metadata()}
        return messages, metadata

    (msg_a, meta_a), (msg_b, meta_b) = read(a), read(b)
    data = "equal" if msg_a == msg_b else "DIFFERS"
    fields = []
    for name in sorted(set(meta_a) | set(meta_b)):
        ra, rb = meta_a.get(name, {}), meta_b.get(name, {})
        for key in sorted(set(ra) | set(rb)):
            if ra.get(key) != rb.get(key):
                try:
                    fields += _provenance_fields(json.loads(ra.get(key, "{}")), json.loads(rb.get(key, "{}")))
                except json.JSONDecodeError:
                    fields.append(f"{name}.{key}")
    return f"mcap: messages {data}; metadata fields differing: {fields}"


def _checkpoint(a: Path, b: Path, ignore_timing: bool) -> str | None:
    import torch

    ca, cb = (torch.load(p, map_location="cpu", weights_only=True) for p in (a, b))
    weights = ca.pop("state_dict"), cb.pop("state_dict")
    same_weights = weights[0].keys() == weights[1].keys() and all(
        torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    if ignore_timing:
        ca, cb = _drop_timing(ca), _drop_timing(cb)
    fields = _provenance_fields(ca, cb)
    if same_weights and not fields:
        return None
    return f"checkpoint: weights {'equal' if same_weights else 'DIFFER'}; entries differing: {fields}"


def describe(a: Path, b: Path, ignore_timing: bool) -> str | None:
    """Why ``a`` and ``b`` differ (None: they do not, once timing is left out where asked)."""
    if a.read_bytes() == b.read_bytes():
        return None
    if a.suffix == ".parquet":
        return _parquet(a, b)
    if a.suffix == ".mcap":
        return _mcap(a, b)
    if a.suffix == ".pt":
        return _checkpoint(a, b, ignore_timing)
    if a.suffix == ".json":
        ja, jb = json.loads(a.read_text()), json.loads(b.read_text())
        if ignore_timing:
            ja, jb = _drop_timing(ja), _drop_timing(jb)
            if ja == jb:
                return None
        keys = _provenance_fields(ja, jb) if isinstance(ja, dict) else ["<root>"]
        return f"json: keys differing: {keys}"
    if a.suffix == ".md" and ignore_timing:
        keep = lambda path: [l for l in path.read_text().splitlines() if not any(t in l for t in TIMING_LINES)]  # noqa: E731
        if keep(a) == keep(b):
            return None
        return "text differs beyond the timing lines"
    return f"bytes differ ({a.stat().st_size} against {b.stat().st_size} bytes)"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", default="HEAD", help="git revision, or WORKTREE (default: HEAD)")
    parser.add_argument("--after", default=WORKTREE, help="git revision, or WORKTREE (default: WORKTREE)")
    parser.add_argument("--keep", type=Path, default=None, metavar="DIR",
                        help="build both sides under DIR/before and DIR/after and keep them")
    parser.add_argument("--no-run", action="store_true",
                        help="compare DIR/before and DIR/after of an earlier --keep DIR without building them again")
    parser.add_argument("--ignore-timing", action="store_true",
                        help="leave out the timed inferences of metrics.json and the model cards")
    args = parser.parse_args()
    if args.no_run and args.keep is None:
        parser.error("--no-run needs --keep DIR")
    base = args.keep or Path(tempfile.mkdtemp(prefix="compare-repro-"))
    sides = {"before": base / "before", "after": base / "after"}
    if not args.no_run:
        for side, revision in (("before", args.before), ("after", args.after)):
            if sides[side].exists():
                shutil.rmtree(sides[side])
            export(revision, sides[side])
        print(f"dvc repro of {args.before} in {sides['before']} and of {args.after} in {sides['after']} ...", flush=True)
        with concurrent.futures.ThreadPoolExecutor(2) as pool:
            results = dict(zip(sides, pool.map(repro, sides.values())))
        for side, result in results.items():
            if result.returncode != 0:
                print(f"{side}: dvc repro failed\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}", file=sys.stderr)
                return 2
    found = {side: artefacts(root) for side, root in sides.items()}
    names = sorted(set(found["before"]) | set(found["after"]))
    differing: dict[str, str] = {}
    same_bytes = 0
    for name in names:
        a, b = found["before"].get(name), found["after"].get(name)
        if a is None or b is None:
            differing[name] = f"only {'after' if a is None else 'before'}"
            continue
        same_bytes += a.read_bytes() == b.read_bytes()
        why = describe(a, b, args.ignore_timing)
        if why:
            differing[name] = why
    for name, why in differing.items():
        print(f"  {name}: {why}")
    if args.keep is None:
        shutil.rmtree(base, ignore_errors=True)
    print(json.dumps({"before": args.before, "after": args.after, "files": len(names),
                      "identical": len(names) - len(differing), "same_bytes": same_bytes,
                      "differing_in_timing_only": len(names) - len(differing) - same_bytes, "differing": len(differing),
                      "differing_files": sorted(differing)}))
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
