"""Stopping a run cleanly: the signals that ask the loop to save a checkpoint and exit."""

from __future__ import annotations

import logging
import os
import signal
import threading

log = logging.getLogger("footsteps.train")


class StopRequest:
    """Set by SIGTERM/SIGINT and by the scheduler's preemption signal (SIGUSR2, or
    $SUBMITIT_PREEMPT_SIGNAL as submitit reads it); the loop saves and exits at the next
    minibatch boundary. The handlers found on entry (e.g. submitit's requeue handler) stay in
    `previous`, so a job wrapper (footsteps.training.jobs) can hand the signal on once the
    checkpoint is written. Outside the main thread (thread pools) no handler is installed."""

    def __init__(self):
        self.signal: int | None = None
        self._previous = {}

    @property
    def previous(self) -> dict:
        return dict(self._previous)

    @staticmethod
    def signals() -> list[int]:
        sigs = [signal.SIGTERM, signal.SIGINT]
        preempt = getattr(signal, "SIG" + os.environ.get("SUBMITIT_PREEMPT_SIGNAL", "USR2"), None)
        if preempt is not None and preempt not in sigs:
            sigs.append(preempt)
        return sigs

    def __enter__(self):
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in self.signals():
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame):
        if self.signal is not None:  # a second signal: stop now
            raise KeyboardInterrupt
        self.signal = signum
        log.warning("received %s: saving a checkpoint and stopping", signal.Signals(signum).name)

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    def __bool__(self):
        return self.signal is not None
