"""Train the high-level policy with PPO: `python -m footsteps.train arch=locomotion`.

A linear script over small builders, in the spirit of TorchRL's sota PPO: make_env,
make_models, make_loss, a Collector, and the update loop. Metrics go under train/, loss/ and
time/ with step = collected frames. A checkpoint (weights, optimizer, normalization statistics,
frames, RNG states, resolved config) is written atomically every `checkpoint_every` updates, at
the end and on SIGTERM/SIGINT; running again in the same run folder continues from it.
"""

from __future__ import annotations

import logging
import signal
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from footsteps.config import Config, register_configs

log = logging.getLogger("footsteps.train")
register_configs()


class StopRequest:
    """Set by SIGTERM/SIGINT; the loop saves and exits at the next minibatch boundary."""

    def __init__(self):
        self.signal: int | None = None
        self._previous = {}

    def __enter__(self):
        for sig in (signal.SIGTERM, signal.SIGINT):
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
    from hydra.core.hydra_config import HydraConfig

    cfg: Config = OmegaConf.to_object(dcfg)
    run_dir = Path(cfg.run_dir or HydraConfig.get().runtime.output_dir)
    metrics = run_training(cfg, run_dir)
    return float(metrics.get("train/episode_reward", float("nan")))


if __name__ == "__main__":
    main()
