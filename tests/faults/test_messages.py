"""User and machine faults end in one clear line and exit status 2, never a traceback.

Each test runs the real ``outcome`` command (a subprocess, so its stderr is what a user
sees) and checks the message names the file, key or value at fault. The file-system
faults are real: an immutable folder (``chattr +i``, which binds root too), a read-only
mount and a full tmpfs; a test skips, saying why, where the machine cannot make them.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
import yaml

from pipeline.errors import ConfigError
from pipeline.provenance import METADATA_KEY
from pipeline.runner import check_scheduler_address
from schemas.modes import MODES_JSON_SCHEMA, MODES_JSON_VERSION
from stages.models.checkpoint import save_checkpoint
from stages.models.zoo import InputSpec, create_model
from tests.conftest import write_params

TASK = "cuboid_placement"
SIMULATE = ("run", "simulate", "--task", TASK, "--workers", "0", "--set", f"tasks.{TASK}.episodes=2")


def outcome(*args, cwd: Path | None = None, **env: str) -> subprocess.CompletedProcess:
    """Run the ``outcome`` command; a wide terminal, so rich wraps no line of the checks."""
    return subprocess.run([sys.executable, "-m", "cli.main", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, "COLUMNS": "200", **env}, timeout=120, check=False)


def assert_clear(result: subprocess.CompletedProcess, *words: str) -> str:
    """Exit status 2, one ``error:`` message holding every word, no traceback; the message."""
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    message = result.stderr[result.stderr.index("error: "):]
    for word in words:
        assert word in message, message
    return message


def _machine(*command: str) -> str | None:
    """None when ``command`` works here, else why not."""
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=30, check=False)
    except OSError as error:
        return f"{command[0]}: {error}"
    return None if done.returncode == 0 else f"{' '.join(command)}: {done.stderr.strip() or done.returncode}"


@contextlib.contextmanager
def mounted_tmpfs(folder: Path, options: str) -> Iterator[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    why = _machine("mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder))
    if why:
        pytest.skip(f"cannot mount a tmpfs here ({why})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


# --- the file system ---------------------------------------------------------------------


def test_an_immutable_output_folder_is_named(tmp_path):
    root = tmp_path / "root"
    write_params(root)
    why = _machine("chattr", "+i", str(root))
    if why:
        pytest.skip(f"cannot make a folder immutable here ({why})")
    try:
        message = assert_clear(outcome(*SIMULATE, "--root", root), f"{root / 'datasets'}:", "Operation not permitted",
                               "--root")
    finally:
        subprocess.run(["chattr", "-i", str(root)], check=True)
    assert message.count("\n") == 1


def test_a_read_only_file_system_is_named(tmp_path):
    root = tmp_path / "root"
    write_params(root)
    with mounted_tmpfs(root / "datasets", "ro,size=64k"):
        assert_clear(outcome(*SIMULATE, "--root", root), str(root / "datasets"), "Read-only file system",
                     "the output folder is read-only")


def test_a_full_disk_names_the_file_and_what_to_do(tmp_path):
    with mounted_tmpfs(tmp_path / "root", "size=512k") as root:
        write_params(root)
        with pytest.raises(OSError), open(root / "filler", "wb") as filler:
            while True:
                filler.write(bytes(1 << 16))
                filler.flush()
        message = assert_clear(outcome(*SIMULATE, "--root", root), str(root), "No space left on device",
                               "the disk is full: free space or set a different --root")
        assert f"{root}/datasets/" in message  # the file being written, not only the root


def test_debug_shows_the_traceback(tmp_path):
    folder = tmp_path / "params"
    folder.mkdir()
    plain = outcome("run", "simulate", "--task", TASK, "--params", folder)
    assert_clear(plain, str(folder), "is a folder")
    for result in (outcome("--debug", "run", "simulate", "--task", TASK, "--params", folder),
                   outcome("run", "simulate", "--task", TASK, "--params", folder, "--debug"),
                   outcome("run", "simulate", "--task", TASK, "--params", folder, OUTCOME_DEBUG="1")):
        assert "Traceback" in result.stderr and "ConfigError" in result.stderr, result.stderr
        assert result.returncode != 0


# --- parameters and the cluster ------------------------------------------------------------


def test_params_that_are_a_folder_or_missing_are_named(tmp_path):
    assert_clear(outcome("run", "simulate", "--task", TASK, "--params", tmp_path), f"{tmp_path}: is a folder",
                 "expected a parameter file")
    missing = tmp_path / "nope.yaml"
    assert_clear(outcome("run", "simulate", "--task", TASK, "--params", missing),
                 f"{missing}: parameter file not found")


def test_a_scheduler_address_of_another_form_is_refused_before_any_work(tmp_path):
    write_params(tmp_path)
    for address in ("notaurl", "tcp://127.0.0.1"):
        assert_clear(outcome(*SIMULATE, "--root", tmp_path, "--scheduler", address), repr(address), "tcp://HOST:PORT")
    assert not (tmp_path / "datasets").exists()
    assert_clear(outcome(*SIMULATE, "--root", tmp_path, DASK_SCHEDULER_ADDRESS="10.0.0.5:port"),
                 "$DASK_SCHEDULER_ADDRESS '10.0.0.5:port'", "tcp://HOST:PORT")


@pytest.mark.parametrize("address", ["tcp://10.0.0.5:8786", "10.0.0.5:8786", "tls://scheduler.lan:8786",
                                     "tcp://[::1]:8786"])
def test_scheduler_addresses_that_dask_takes_pass_the_check(address):
    assert check_scheduler_address(address, "--scheduler") == address
    with pytest.raises(ConfigError, match="tcp://HOST:PORT"):
        check_scheduler_address(address.replace("8786", "99999"), "--scheduler")


def test_a_no_workers_timeout_that_is_not_a_duration_is_refused(tmp_path):
    write_params(tmp_path)
    assert_clear(outcome(*SIMULATE, "--root", tmp_path, "--no-workers-timeout", "0"), "--no-workers-timeout",
                 "positive number of seconds")
    assert_clear(outcome(*SIMULATE, "--root", tmp_path, OUTCOME_NO_WORKERS_TIMEOUT="soon"),
                 "$OUTCOME_NO_WORKERS_TIMEOUT 'soon'", "positive number of seconds")


# --- artefacts -----------------------------------------------------------------------------


@pytest.mark.parametrize("provenance, words", [
    ("{not json", ["provenance is not valid JSON"]),
    (json.dumps({"schema": "simulate.episodes", "stage": "simulate"}), ["lacks", "'schema_version'", "'params_hash'"]),
    (json.dumps({"schema": "x", "schema_version": "one", "stage": "s", "params_hash": "h"}),
     ["'schema_version'", "'one'"]),
])
def test_malformed_provenance_says_what_is_wrong(tmp_path, provenance, words):
    path = tmp_path / "episodes.parquet"
    table = pa.table({"episode": [0, 1]}).replace_schema_metadata({METADATA_KEY: provenance})
    pq.write_table(table, path)
    assert_clear(outcome("show", path), f"{path}: ", *words)


def _checkpoint(path: Path, **changes) -> Path:
    model = create_model("cnn_small", num_classes=3, input_spec=InputSpec(height=32, width=32))
    save_checkpoint(path, model, ["success", "a", "b"], {}, task=TASK)
    payload = torch.load(path, weights_only=True)
    for key, value in changes.items():
        if value is None:
            del payload[key]
        else:
            payload[key] = value(payload[key]) if callable(value) else value
    torch.save(payload, path)
    return path


def test_a_checkpoint_without_input_spec_is_named(tmp_path):
    path = _checkpoint(tmp_path / "model.pt", input_spec=None)
    assert_clear(outcome("predict", path, tmp_path / "depth.npy", "--root", tmp_path), f"{path}:", "'input_spec'")


def test_weights_that_do_not_fit_the_model_name_the_parameter_and_both_shapes(tmp_path):
    fewer = _checkpoint(tmp_path / "classes.pt", classes=["success", "a"])
    assert_clear(outcome("predict", fewer, tmp_path / "depth.npy", "--root", tmp_path),
                 f"{fewer}:", "parameter 'head.3.weight'", "(3, 64)", "(2, 64)")
    channels = _checkpoint(tmp_path / "channels.pt", input_spec=lambda spec: {**spec, "channels": ["gx"]})
    assert_clear(outcome("predict", channels, tmp_path / "depth.npy", "--root", tmp_path),
                 f"{channels}:", "parameter 'features.0.0.weight'", "(8, 3, 3, 3)", "(8, 1, 3, 3)")
    spec = _checkpoint(tmp_path / "spec.pt", input_spec=lambda spec: {**spec, "height": "tall"})
    assert_clear(outcome("predict", spec, tmp_path / "depth.npy", "--root", tmp_path), f"{spec}:", "height 'tall'")


# --- text from files and users is printed as it is -----------------------------------------


def _catalogue(root: Path) -> None:
    folder = root / "datasets" / TASK / "modes"
    folder.mkdir(parents=True)
    apart = [{"feature": "offset [x]", "difference_sd": 1.5}]
    catalogue = {"counts": {"placements": 10, "failures": 4, "success": 6, "noise": 1},
                 "modes": [{"key": "m", "size": 3, "sets_apart": apart}]}
    (folder / "modes.json").write_text(json.dumps({"schema": MODES_JSON_SCHEMA, "version": MODES_JSON_VERSION,
                                                   **catalogue}))


@pytest.mark.parametrize("action", ["[/x] regrasp", "regrasp [carefully] and place", "[bold]lift[/bold]"])
def test_labels_are_printed_literally(tmp_path, action):
    _catalogue(tmp_path)
    labelled = outcome("label", TASK, "m", action, "--root", tmp_path)
    assert labelled.returncode == 0, labelled.stderr
    assert f"m -> {action}" in labelled.stdout
    assert yaml.safe_load((tmp_path / "labels" / f"{TASK}.yaml").read_text()) == {"m": action}
    modes = outcome("modes", TASK, "--root", tmp_path)
    assert modes.returncode == 0, modes.stderr
    assert action in modes.stdout and "offset [x]" in modes.stdout


def test_a_prediction_prints_mode_and_action_literally(capsys):
    from rich.console import Console

    from cli.predict import print_prediction, warn_unlabelled

    result = {"model": "m.pt", "task": TASK, "kind": "classifier", "image": "scan [1].png",
              "probabilities": {"[/x]": 0.7, "success": 0.3}, "mode": "[/x]", "action": "regrasp [carefully] and place",
              "labels": "labels/[a].yaml", "unlabelled": ["[red]b"]}
    console = Console(width=200)
    warn_unlabelled(result, console)
    print_prediction(result, False, console)
    out = capsys.readouterr().out
    for text in ("scan [1].png", "most likely: [/x] -> regrasp [carefully] and place", "labels/[a].yaml: [red]b"):
        assert text in out, out


def test_a_stage_summary_prints_paths_literally(tmp_path):
    root = tmp_path / "[b]root[/b]"
    write_params(root)
    done = outcome(*SIMULATE, "--root", root)
    assert done.returncode == 0, done.stderr
    assert str(root / "datasets" / TASK / "episodes") in done.stderr
