"""Train the high-level policy with PPO: `python -m footsteps.train arch=locomotion`.

A linear script over small builders, in the spirit of TorchRL's sota PPO: make_env,
make_models, make_loss, a Collector, and the update loop. Metrics go under train/, loss/ and
time/ with step = collected frames. A checkpoint (weights, optimizer, normalization statistics,
frames, RNG states, resolved config) is written atomically every `checkpoint_every` updates, at
the end and on SIGTERM/SIGINT; running again in the same run folder continues from it.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from pathlib import Path

import hydra
from omegaconf import DictConfig

from footsteps.config import Config, register_configs

log = logging.getLogger("footsteps.train")
register_configs()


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


def run_training(cfg: Config, run_dir: Path) -> dict:
    """Train per `cfg` in `run_dir`; returns the final metrics. Importable for tests/sweeps."""
    from footsteps.training.loop import Trainer

    trainer = Trainer(cfg, run_dir)
    try:
        with StopRequest() as stop:
            return trainer.train(stop)
    finally:
        trainer.close()


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(dcfg: DictConfig) -> float:
    # One run, or one job of a multirun (status file, skip when done, a failed job does not
    # stop the sweep, per-job thread budget, wandb group): footsteps.training.jobs.
    from footsteps.training.jobs import run_job

    return run_job(dcfg)


if __name__ == "__main__":
    main()
