"""One writer per output: a lock file beside each output, naming the process that holds it.

A stage holds ``.NAME.lock`` beside every file or folder it writes (``NAME`` the output's
name) from before its first output until its last; a second run that wants the same output
fails at once with a :class:`pipeline.errors.StageError` naming the holder (PID, host,
start time and command), instead of both writing into one folder. A lock whose holder has
died (``kill -9``, a crash) is taken over: on the same host a holder is dead when no process
of that PID with that start time runs. Locks held by a process on another host are never
taken over (the message says how to remove one by hand).

Leftovers of interrupted writes (:mod:`pipeline.atomic`'s hidden ``.NAME.partial-*`` folders
and ``.NAME.tmp-*`` files) carry their writer's PID and host in their names, so they are
removed only when their owner is dead.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from pipeline.errors import StageError

_held: dict[Path, int] = {}  # lock path -> how many times this process holds it


def lock_path(output: Path) -> Path:
    """The lock file of ``output`` (a hidden file beside it)."""
    output = Path(output)
    return output.parent / f".{output.name}.lock"


def _start_ticks(pid: int) -> int | None:
    """When process ``pid`` started, in clock ticks since boot (Linux ``/proc``), None if unknown."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(text.rpartition(")")[2].split()[19])


@dataclass(frozen=True)
class Holder:
    """Who holds a lock, or owns a partial output."""

    pid: int
    host: str
    started_ticks: int | None = None
    since: str = ""
    command: str = ""

    @classmethod
    def me(cls) -> Holder:
        pid = os.getpid()
        return cls(pid, socket.gethostname(), _start_ticks(pid), time.strftime("%Y-%m-%d %H:%M:%S"),
                   " ".join(Path(sys.argv[0]).name.split() + sys.argv[1:])[:300])

    def is_alive(self) -> bool:
        """False only when the holder certainly died (same host, no such process)."""
        if self.host != socket.gethostname():
            return True
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass  # a process of another user: alive
        ticks = _start_ticks(self.pid)
        return self.started_ticks is None or ticks is None or ticks == self.started_ticks

    def describe(self) -> str:
        what = f"process {self.pid} on {self.host}"
        if self.since:
            what += f" since {self.since}"
        return what + (f" ({self.command})" if self.command else "")


def owner_tag() -> str:
    """``PID@HOST`` of this process, for the names of its temporary files and folders."""
    return f"{os.getpid()}@{socket.gethostname()}"


def owner_of(tag: str) -> Holder:
    """The owner named by an :func:`owner_tag` (a bare PID: this host)."""
    pid, _, host = tag.partition("@")
    return Holder(int(pid) if pid.isdigit() else -1, host or socket.gethostname())


def _read_holder(path: Path) -> Holder | None:
    try:
        data = json.loads(path.read_text())
        return Holder(**{k: data[k] for k in Holder.__dataclass_fields__ if k in data})
    except FileNotFoundError:
        return None
    except (OSError, ValueError, TypeError):
        return Holder(-1, "", None, "", "unreadable lock file")  # a half-written lock: its writer died at once


def _try_create(path: Path, holder: Holder) -> bool:
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        return False
    try:
        with os.fdopen(fd, "w") as handle:
            json.dump(asdict(holder), handle)
    except OSError as error:  # a full disk: no lock left behind, and the file named
        path.unlink(missing_ok=True)
        raise OSError(error.errno, error.strerror, str(path)) from error
    return True


@contextlib.contextmanager
def output_lock(output: Path) -> Iterator[None]:
    """Hold the lock of ``output`` for the ``with`` block (re-entrant within one process).

    Raises:
        StageError: Another live process holds it.
    """
    path = lock_path(output).absolute()
    if _held.get(path):
        _held[path] += 1
        try:
            yield
        finally:
            _held[path] -= 1
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    me = Holder.me()
    while not _try_create(path, me):
        holder = _read_holder(path)
        if holder is None:
            continue  # released between our attempt and the read
        if holder.is_alive() and holder.pid != -1:
            raise StageError(f"{output}: another run is writing it: {holder.describe()}. Wait for it to finish or "
                             f"stop it; if that process is gone (another host), delete {path}")
        with contextlib.suppress(FileNotFoundError):
            stale = path.with_name(f"{path.name}.stale-{owner_tag()}")
            os.replace(path, stale)  # one taker wins the rename; the others retry and meet its lock
            stale.unlink()
    _held[path] = 1
    try:
        yield
    finally:
        _held.pop(path, None)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)


@contextlib.contextmanager
def output_locks(outputs: list[Path]) -> Iterator[None]:
    """Hold the locks of every output (in sorted order, so two stages cannot deadlock)."""
    with contextlib.ExitStack() as stack:
        for output in sorted({Path(o).absolute() for o in outputs}):
            stack.enter_context(output_lock(output))
        yield
