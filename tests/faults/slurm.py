"""A one-node SLURM cluster for the tests: munged, slurmctld and slurmd, started and stopped by the test.

Everything lives in one folder (configuration, state, spool, logs) but munge's key and
socket (a folder of their own under the temporary directory, removed after); the daemons run in the foreground as this process's children, on ports of their
own, so nothing of the machine's own configuration is read or changed. Needs root (slurmd
starts jobs as their user) and Debian's ``slurmctld``, ``slurmd``, ``slurm-client`` and
``munge`` (``scripts/install-system-deps.sh --test`` installs them).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.faults.dask_processes import stop, wait_for

DAEMONS = ("munged", "slurmctld", "slurmd", "sbatch", "sinfo")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _memory_mb() -> int:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemTotal:"):
            return int(line.split()[1]) // 1024
    return 1024


def missing() -> str | None:
    """Why a one-node SLURM cluster cannot start here, or None."""
    absent = [name for name in DAEMONS if shutil.which(name) is None
              and not Path("/usr/sbin", name).exists()]
    if absent:
        return f"no {', '.join(absent)} (Debian: apt-get install slurmctld slurmd slurm-client munge)"
    if os.geteuid() != 0:
        return "slurmd needs root to start jobs"
    return None


def _config(folder: Path, munge: Path, node: str) -> str:
    return f"""ClusterName=outcome-test
SlurmctldHost={node}(127.0.0.1)
SlurmctldPort={_free_port()}
SlurmdPort={_free_port()}
AuthType=auth/munge
AuthInfo=socket={munge}/munge.socket
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation={folder}/state
SlurmdSpoolDir={folder}/spool
SlurmctldPidFile={folder}/slurmctld.pid
SlurmdPidFile={folder}/slurmd.pid
SlurmctldLogFile={folder}/log/slurmctld.log
SlurmdLogFile={folder}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
NodeName={node} NodeAddr=127.0.0.1 CPUs={os.cpu_count()} RealMemory={_memory_mb() // 2} State=UNKNOWN
PartitionName=debug Nodes={node} Default=YES MaxTime=INFINITE State=UP
"""


@contextlib.contextmanager
def slurm_cluster(folder: Path) -> Iterator[dict[str, str]]:
    """A running one-node cluster; yields the environment variables that point a client at it."""
    reason = missing()
    if reason:
        pytest.skip(f"no one-node SLURM cluster: {reason}")
    for sub in ("state", "spool", "log"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    # munged wants its socket's folder, and every folder above it, searchable by all: not so a test's tmp_path.
    munge = Path(tempfile.mkdtemp(prefix="outcome-munge-"))
    munge.chmod(0o755)
    key = munge / "munge.key"
    key.write_bytes(os.urandom(1024))
    key.chmod(0o400)
    node = socket.gethostname().split(".")[0]
    conf = folder / "slurm.conf"
    conf.write_text(_config(folder, munge, node))
    env = {**os.environ, "SLURM_CONF": str(conf)}
    commands = [
        ["munged", "-F", f"--key-file={key}", f"--socket={munge}/munge.socket", f"--pid-file={munge}/munged.pid",
         f"--log-file={munge}/munged.log", f"--seed-file={munge}/seed"],
        ["slurmctld", "-D", "-f", str(conf)],
        ["slurmd", "-D", "-N", node, "-f", str(conf)],
    ]
    processes: list[subprocess.Popen] = []
    try:
        for command in commands:
            binary = shutil.which(command[0]) or f"/usr/sbin/{command[0]}"
            processes.append(subprocess.Popen([binary, *command[1:]], env=env, cwd=folder,
                                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            if command[0] == "munged":
                wait_for(lambda: (munge / "munge.socket").exists(), "munge socket", timeout_s=20)
        wait_for(lambda: "idle" in subprocess.run(["sinfo", "-h", "-o", "%t"], env=env, capture_output=True, text=True,
                                                  check=False).stdout, "idle SLURM node", timeout_s=30, poll_s=0.5)
        yield {"SLURM_CONF": str(conf)}
    finally:
        subprocess.run(["scancel", "--full", "--partition", "debug"], env=env, capture_output=True, check=False)
        for process in reversed(processes):
            stop(process)
        shutil.rmtree(munge, ignore_errors=True)
