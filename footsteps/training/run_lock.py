"""One live job per run folder: an exclusive lock file holding the owner's pid, host and start.

The lock is created with O_CREAT | O_EXCL, so of two jobs started on one folder exactly one gets
it; the other fails at once, naming the holder. A lock is stale, and taken over, when

* its holder is on this host and its pid is gone, or that pid now belongs to another process (a
  reused pid): the lock records the holder's process start time (Linux: /proc/<pid>/stat), and a
  lock without one is judged by its `started` time against the process's own start;
* its holder is on another host (a shared file system) and it has not been refreshed for
  `lease_s` seconds: the holder touches it after every update (`refresh`);
* it is damaged (not a JSON object, `null`, a pid that is not a positive integer) and older than
  DAMAGED_GRACE_S (a lock is written at once after it is created): the reason is logged.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import time
from pathlib import Path

from footsteps.run_folder import lock_file

log = logging.getLogger("footsteps.train")

DAMAGED_GRACE_S = 10.0  # a lock file younger than this may still be being written
MAX_LOCK_BYTES = 4096
_MAX_PID = 1 << 22  # Linux's pid_max limit


class RunFolderBusyError(RuntimeError):
    """Another live job holds the run folder."""


def _valid_pid(pid) -> bool:
    return isinstance(pid, int) and not isinstance(pid, bool) and 0 < pid < _MAX_PID


def _pid_alive(pid: int) -> bool:
    if not _valid_pid(pid):  # os.kill(0 or -1, ...) would address a process group, or all
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    except OSError:
        return False
    return True


def process_start(pid: int) -> int | None:
    """The start time of process `pid` in clock ticks after boot (/proc/<pid>/stat), or None."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
        return int(text[text.rindex(")") + 2 :].split()[19])  # field 22: starttime
    except (OSError, ValueError, IndexError):
        return None


def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None


def _process_start_epoch(pid: int) -> float | None:
    """Process `pid`'s start as a Unix time (boot time + start ticks), or None off Linux."""
    ticks = process_start(pid)
    if ticks is None:
        return None
    try:
        btime = next(
            int(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines() if line.startswith("btime ")
        )
        return btime + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, StopIteration):
        return None


def _same_process(holder: dict) -> bool:
    """Whether the live pid of a lock written on this host is still the process that wrote it."""
    pid = holder["pid"]
    recorded, boot = holder.get("proc_start"), holder.get("boot_id")
    if isinstance(recorded, int) and not isinstance(recorded, bool):
        if boot is not None and boot != _boot_id():
            return False  # written before a reboot: every pid since is another process
        now = process_start(pid)
        return now is None or now == recorded
    started = holder.get("started")  # a lock of an older footsteps: compare wall-clock starts
    begun = _process_start_epoch(pid)
    if isinstance(started, str) and begun is not None:
        try:
            written = time.mktime(time.strptime(started, "%Y-%m-%dT%H:%M:%S"))
        except ValueError:
            return True
        return begun <= written + 2.0  # the process began after the lock was written: not its writer
    return True


class RunLock:
    def __init__(self, run_dir: str | Path, lease_s: float = 3600.0):
        self.path = lock_file(run_dir)
        self.lease_s = float(lease_s)
        self.held = False

    def holder(self) -> dict | None:
        """The lock's content; None: no lock; {}: being written, or damaged (judged by age)."""
        try:
            with open(self.path, "rb") as f:
                data = f.read(MAX_LOCK_BYTES + 1)
        except FileNotFoundError:
            return None
        except OSError:
            return {}
        try:
            holder = json.loads(data) if len(data) <= MAX_LOCK_BYTES else None
        except ValueError:
            return {}
        if not isinstance(holder, dict) or not _valid_pid(holder.get("pid")):
            return {}
        return holder

    def stale_reason(self, holder: dict) -> str | None:
        """Why the lock may be taken over, or None while its holder may be alive."""
        try:
            age = time.time() - self.path.stat().st_mtime
        except FileNotFoundError:
            return "it is gone"
        if not holder:
            if age > DAMAGED_GRACE_S:
                return f"it is damaged (not a footsteps lock: a JSON object with a pid) and {age:.0f} s old"
            return None
        if holder.get("host") == socket.gethostname():
            pid = holder["pid"]
            if not _pid_alive(pid):
                return f"its holder, pid {pid} on this host, is gone"
            if not _same_process(holder):
                return f"pid {pid} on this host is now another process than the job that took the lock"
            return None
        if age > self.lease_s:
            return f"it has not been refreshed for {age:.0f} s (lock_lease_s={self.lease_s:g})"
        return None

    def _stale(self, holder: dict) -> bool:
        return self.stale_reason(holder) is not None

    def acquire(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self.holder()
                if holder is None:
                    continue  # released meanwhile
                reason = self.stale_reason(holder)
                if reason is None:
                    raise RunFolderBusyError(self._busy_message(holder)) from None
                log.warning("taking over the lock %s: %s", self.path, reason)
                self.path.unlink(missing_ok=True)  # the holder is gone: take over
                continue
            with os.fdopen(fd, "w") as f:
                json.dump(
                    {
                        "pid": os.getpid(),
                        "host": socket.gethostname(),
                        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                        "proc_start": process_start(os.getpid()),
                        "boot_id": _boot_id(),
                    },
                    f,
                )
            self.held = True
            return self
        raise RunFolderBusyError(self._busy_message(self.holder() or {}))

    def _busy_message(self, holder: dict) -> str:
        who = (
            f"pid {holder.get('pid')} on host {holder.get('host')}, started {holder.get('started')}"
            if holder
            else "a job whose lock file is unreadable (it is being written, or damaged: "
            f"taken over once {DAMAGED_GRACE_S:.0f} s old)"
        )
        return (
            f"run folder {self.path.parent} is in use by {who} (lock file {self.path}). "
            "Wait for that job to end, or train in another run_dir. If that job is dead on another "
            f"host, delete the lock file (it is taken over by itself after {self.lease_s:.0f} s "
            "without an update: lock_lease_s)"
        )

    def refresh(self) -> None:
        if self.held:
            with contextlib.suppress(FileNotFoundError):
                os.utime(self.path)

    def release(self) -> None:
        if not self.held:
            return
        holder = self.holder() or {}
        if holder.get("pid") == os.getpid() and holder.get("host") == socket.gethostname():
            self.path.unlink(missing_ok=True)
        self.held = False

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
