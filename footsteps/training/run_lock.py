"""One live job per run folder: an exclusive lock file holding the owner's pid, host and start.

The lock is created with O_CREAT | O_EXCL, so of two jobs started on one folder exactly one gets
it; the other fails at once, naming the holder. A lock is stale, and taken over, when its pid is
gone on this host, or, for a holder on another host (a shared file system), when it has not been
refreshed for `lease_s` seconds: the holder touches it after every update (`refresh`).
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

from footsteps.run_folder import LOCK_FILE as LOCK_NAME
from footsteps.run_folder import lock_file


class RunFolderBusyError(RuntimeError):
    """Another live job holds the run folder."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class RunLock:
    def __init__(self, run_dir: str | Path, lease_s: float = 3600.0):
        self.path = lock_file(run_dir)
        self.lease_s = float(lease_s)
        self.held = False

    def holder(self) -> dict | None:
        try:
            return json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            return {}  # being written, or damaged: judged by its age below

    def _stale(self, holder: dict) -> bool:
        try:
            age = time.time() - self.path.stat().st_mtime
        except FileNotFoundError:
            return True
        if holder.get("host") == socket.gethostname() and isinstance(holder.get("pid"), int):
            return not _pid_alive(holder["pid"])
        return age > self.lease_s

    def acquire(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self.holder()
                if holder is None:
                    continue  # released meanwhile
                if not self._stale(holder):
                    raise RunFolderBusyError(self._busy_message(holder)) from None
                self.path.unlink(missing_ok=True)  # the holder is gone: take over
                continue
            with os.fdopen(fd, "w") as f:
                json.dump({"pid": os.getpid(), "host": socket.gethostname(),
                           "started": time.strftime("%Y-%m-%dT%H:%M:%S")}, f)
            self.held = True
            return self
        raise RunFolderBusyError(self._busy_message(self.holder() or {}))

    def _busy_message(self, holder: dict) -> str:
        who = (f"pid {holder.get('pid')} on host {holder.get('host')}, started {holder.get('started')}"
               if holder else "a job whose lock file is unreadable")
        return (
            f"run folder {self.path.parent} is in use by {who} (lock file {self.path}). "
            "Wait for that job to end, or train in another run_dir. If that job is dead on another "
            f"host, delete the lock file (it is taken over by itself after {self.lease_s:.0f} s "
            "without an update: lock_lease_s)"
        )

    def refresh(self) -> None:
        if self.held:
            try:
                os.utime(self.path)
            except FileNotFoundError:
                pass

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
