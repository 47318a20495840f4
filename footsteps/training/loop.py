"""The PPO training loop over the builders: env, models, loss, collector, logger, checkpoints."""

from __future__ import annotations

import copy
import logging
import math
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf
from tensordict import TensorDictBase
from tqdm import tqdm

from footsteps.config import Config, upgrade_saved_config
from footsteps.config_checks import check_config
from footsteps.run_folder import config_file
from footsteps.training.builders import make_env, make_loss, make_mirror_loss, make_models
from footsteps.training.checkpoint import (
    checkpoint_path,
    load_checkpoint,
    remove_stale_temporaries,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from footsteps.training.collectors import make_collector
from footsteps.task.balance_assist import AssistLevel
from footsteps.training.episode_stats import EpisodeCounts
from footsteps.training.metrics_logger import MetricsLogger
from footsteps.training.resume_check import check_resume_config, with_current_defaults
from footsteps.training.run_lock import RunLock
from footsteps.training.training_video import TrainingVideos
from footsteps.training.update_stats import gaussian_entropy, value_stats

log = logging.getLogger("footsteps.train")


class Trainer:
    def __init__(self, cfg: Config, run_dir: Path, lock: RunLock | None = None):
        check_config(cfg)
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        # The folder is this job's from here on; a caller (train_job) may hold the lock already.
        self._own_lock = lock is None
        self.lock = lock if lock is not None else RunLock(self.run_dir, cfg.lock_lease_s).acquire()
        try:
            self._build()
        except BaseException:
            self._release_lock()
            raise

    def _build(self) -> None:
        cfg = self.cfg
        remove_stale_temporaries(checkpoint_path(self.run_dir).parent)
        if cfg.torch_threads > 0:
            torch.set_num_threads(cfg.torch_threads)
        torch.manual_seed(cfg.seed)
        self.config_dict = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)
        resume_state = self._read_resume_state()  # before the env: a refused resume fails fast
        self.videos = TrainingVideos(cfg, self.run_dir)  # as fast: a bad logger.video_mode
        self.collector = None
        self.env = make_env(cfg, seed=cfg.seed)
        try:
            self.actor, self.critic, self.obs_norm = make_models(cfg, self.env)
            self.loss, self.advantage, self.return_norm = make_loss(cfg, self.actor, self.critic)
            self.mirror_loss = make_mirror_loss(cfg, self.env, self.actor)
            self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=cfg.algo.lr)
            self.frames = 0
            self.updates = 0
            self.assist_level = AssistLevel(cfg.task.balance_assist)
            if resume_state is not None:
                self._resume(resume_state)
        except BaseException:
            self.env.close()
            raise
        # Written after a successful resume check, so a refused resume leaves the run as it was.
        config_file(self.run_dir).write_text(OmegaConf.to_yaml(self.config_dict))
        # History past the checkpoint (a killed run) is cut, so a resumed curve never loops back.
        self.logger = MetricsLogger(cfg.logger, self.run_dir, self.config_dict, self.run_dir.name,
                                    resume_step=self.frames, fresh=not cfg.resume)

    # -- checkpoints ------------------------------------------------------------------------

    def _read_resume_state(self) -> dict | None:
        path = checkpoint_path(self.run_dir)
        if not (self.cfg.resume and path.exists()):
            return None
        state = load_checkpoint(path)
        saved = with_current_defaults(upgrade_saved_config(state["config"]))
        check_resume_config(saved, self.config_dict, str(path))
        return state

    def _resume(self, state: dict) -> None:
        path = checkpoint_path(self.run_dir)
        self.actor.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.return_norm.load_state_dict(state["return_norm"])
        self.frames, self.updates = int(state["frames"]), int(state["updates"])
        self.assist_level.value = float(state.get("balance_assist_level", 1.0))
        set_rng_state(state["rng"])
        self.base_env.load_rng_state(state["env_rng"])
        log.info("resumed %s at %d frames (%d updates)", path, self.frames, self.updates)

    def save(self) -> Path:
        state = {
            "arch": self.cfg.arch.name,
            "policy": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "return_norm": self.return_norm.state_dict(),
            "frames": self.frames,
            "updates": self.updates,
            "balance_assist_level": self.assist_level.value,
            "rng": rng_state(),
            "env_rng": self.base_env.rng_state(),
            "config": self.config_dict,
        }
        return save_checkpoint(checkpoint_path(self.run_dir), state)

    @property
    def base_env(self):
        return self.env.base_env

    # -- loop -------------------------------------------------------------------------------

    def train(self, stop, on_batch=None) -> dict:
        """Train to algo.total_frames; `on_batch(metrics, batch)` after each update (benchmarks)."""
        cfg = self.cfg
        remaining = cfg.algo.total_frames - self.frames
        metrics: dict = {}
        if remaining < cfg.algo.frames_per_batch:
            log.info("run already complete (%d frames)", self.frames)
            return metrics
        self.base_env.curriculum_frames = self.frames
        self.base_env.balance_assist_level = self.assist_level.value
        # Whole batches only (what the loop trains on anyway), so torchrl does not warn that
        # total_frames is not divisible by frames_per_batch.
        remaining -= remaining % cfg.algo.frames_per_batch
        self.collector = make_collector(cfg, self.env, self.actor, remaining)
        bar = tqdm(
            total=cfg.algo.total_frames, initial=self.frames, unit="frames", dynamic_ncols=True,
            disable=not cfg.logger.progress_bar, smoothing=0.1,
        )
        start = time.perf_counter()
        collect_start = start
        for data in self.collector:
            collect_time = time.perf_counter() - collect_start
            update_start = time.perf_counter()
            losses = self.update(data, stop)
            update_time = time.perf_counter() - update_start
            if losses is None:
                # Stopped mid-update: update() put weights, optimizer and normalizers back as
                # they were before this batch, so the checkpoint below describes one point and
                # the batch is collected again on resume.
                break
            # the assist's scale when this batch's collection began (the largest during it)
            assist = self.cfg.task.balance_assist.scale(self.frames, self.assist_level.value)
            self.frames += data.numel()
            self.updates += 1
            self.lock.refresh()
            self.base_env.curriculum_frames = self.frames
            counts = EpisodeCounts.from_batch(data)  # once: the metrics and the assist share it
            self.base_env.balance_assist_level = self.assist_level.observe(
                counts, self.frames, cfg.env.termination.max_steps)
            self.collector.update_policy_weights_()
            metrics = {
                **episode_metrics(data, cfg.env.termination.max_steps, counts),
                **losses,
                "time/fps": data.numel() / (collect_time + update_time),
                "time/collect_fps": data.numel() / collect_time,
                "time/collect_s": collect_time,
                "time/update_s": update_time,
                "train/stair_height": self.cfg.task.curriculum.height(self.frames),
                "train/balance_assist": assist,
                "train/diverged": float(self.base_env.diverged_count),
                "train/self_collision_terminates": float(self.base_env.self_collision_terminates),
            }
            videos = self.videos(self.actor, self.frames - data.numel(), self.frames)
            self.logger.log(metrics, step=self.frames, videos=videos)
            if on_batch is not None:
                on_batch({"frames": self.frames, **metrics}, data)
            bar.update(data.numel())
            bar.set_postfix(fps=f"{metrics['time/fps']:.0f}", reward=f"{metrics.get('train/reward', 0):.3f}")
            if stop:
                break  # the update is complete and counted: the final save below keeps it
            if self.updates % cfg.checkpoint_every == 0:
                self.save()
            collect_start = time.perf_counter()
        bar.close()
        self.save()
        log.info("saved %s at %d frames", checkpoint_path(self.run_dir), self.frames)
        return metrics

    def update(self, data: TensorDictBase, stop) -> dict | None:
        """GAE and clipped-PPO epochs over minibatches, stopped early on KL.

        Returns the loss metrics with the critic's fit to the batch and the policy's entropy
        (footsteps.training.update_stats), or None when `stop` cut it short (nothing changed then)."""
        algo = self.cfg.algo
        before = self._training_state()  # restored if a stop request cuts the update short
        with torch.no_grad():
            data.set(("next", "reward_raw"), data.get(("next", "reward")))
            data.set(
                ("next", "reward"),
                self.return_norm(data.get(("next", "reward")), data.get(("next", "done"))),
            )
            self.advantage(data)
        critic_fit = value_stats(data)  # the rollout's values, before this update changes the critic
        flat = data.reshape(-1)
        stats, kl_stopped, steps = {}, False, 0
        kl_sum, kl_tests = 0.0, 0
        for _ in range(algo.epochs):
            for idx in torch.randperm(flat.numel()).split(algo.minibatch_size):
                if stop:
                    self._restore_training_state(before)
                    return None
                batch = flat[idx]
                if algo.target_kl is not None:
                    # As SB3: skip the step on a minibatch the policy has already moved too far on.
                    kl = self.approx_kl(batch)
                    kl_sum, kl_tests = kl_sum + kl, kl_tests + 1
                    if kl > 1.5 * algo.target_kl:
                        kl_stopped = True
                        break
                out = self.loss(batch)
                loss = out["loss_objective"] + out["loss_critic"]
                if "loss_entropy" in out.keys():
                    loss = loss + out["loss_entropy"]
                if self.mirror_loss is not None:
                    mirror = self.mirror_loss(batch)
                    loss = loss + algo.mirror_coef * mirror
                    stats["mirror"] = stats.get("mirror", 0.0) + float(mirror.detach())
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                grad_norm = torch.nn.utils.clip_grad_norm_(self.loss.parameters(), algo.max_grad_norm)
                self.optimizer.step()
                steps += 1
                if algo.lr_schedule == "kl_adaptive":
                    self._adapt_lr(self.approx_kl(batch))
                for key in ("loss_objective", "loss_critic", "kl_approx", "clip_fraction", "entropy"):
                    if key in out.keys():
                        stats[key] = stats.get(key, 0.0) + float(out[key].detach().mean())
                stats["grad_norm"] = stats.get("grad_norm", 0.0) + float(grad_norm)
            if kl_stopped:
                break
        self.obs_norm.update(flat.get("observation"))
        result = {f"loss/{k}": v / max(steps, 1) for k, v in stats.items()}
        if kl_tests:
            # k3 estimate before each step (TorchRL's loss/kl_approx is k1, over the steps taken).
            result["loss/kl_k3"] = kl_sum / kl_tests
        result["loss/minibatch_steps"] = steps
        result["loss/kl_early_stop"] = float(kl_stopped)
        result["loss/lr"] = self.optimizer.param_groups[0]["lr"]
        log_std = self.actor.module[0].module.log_std
        result["loss/action_std"] = float(log_std.detach().exp().mean())
        return {**result, **critic_fit, "train/policy_entropy": gaussian_entropy(log_std)}

    def _training_state(self) -> dict:
        """A copy of everything an update changes: weights (and observation statistics inside
        them), optimizer moments and step counts, the return normalizer and its running returns."""
        returns = self.return_norm.returns
        return copy.deepcopy({
            "policy": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "optimizer": self.optimizer.state_dict(), "return_norm": self.return_norm.state_dict(),
            "returns": None if returns is None else returns.clone(),
        })

    def _restore_training_state(self, state: dict) -> None:
        self.actor.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.return_norm.load_state_dict(state["return_norm"])
        self.return_norm.returns = state["returns"]

    def _adapt_lr(self, kl: float) -> None:
        """rsl_rl's KL-adaptive step size, from the KL of this minibatch's step. The lr lives in
        the optimizer's param groups, so checkpoints keep it and a resumed run goes on with it."""
        desired = self.cfg.algo.desired_kl
        for group in self.optimizer.param_groups:
            if kl > 2.0 * desired:
                group["lr"] = max(1e-5, group["lr"] / 1.5)
            elif kl < 0.5 * desired:
                group["lr"] = min(1e-2, group["lr"] * 1.5)

    @torch.no_grad()
    def approx_kl(self, batch: TensorDictBase) -> float:
        """KL(old || new) estimated as mean((r - 1) - log r), r = pi_new / pi_old (never < 0)."""
        log_prob = self.actor.get_dist(batch).log_prob(batch.get("action"))
        log_ratio = log_prob - batch.get(self.loss.tensor_keys.sample_log_prob)
        return float((torch.expm1(log_ratio) - log_ratio).mean())

    def close(self) -> None:
        try:
            if self.collector is not None:
                self.collector.shutdown()
            self.logger.finish()
            if not self.env.is_closed:
                self.env.close()
        finally:
            self._release_lock()

    def _release_lock(self) -> None:
        if self._own_lock:
            self.lock.release()


def episode_metrics(data: TensorDictBase, max_steps: int, counts: EpisodeCounts | None = None) -> dict:
    """train/ metrics of one batch: per-step reward and terms, and its episodes (episode_stats:
    the length counts the unfinished episodes; rates and termination causes are per ended one)."""
    nxt = data.get("next")
    metrics = {"train/reward": float(nxt.get("reward_raw").mean())}
    for name, value in nxt.get("reward_terms").items():
        metrics[f"train/reward_terms/{name}"] = float(value.mean())
    stats = (counts or EpisodeCounts.from_batch(data)).summary(max_steps)
    metrics.update({f"train/{k}": v for k, v in stats.items() if not math.isnan(v)})
    return metrics
