"""PPO behind the Learner interface: return scaling, GAE, clipped-PPO epochs over minibatches."""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDictBase

from footsteps.learners.base import Learner
from footsteps.learners.mirror import make_mirror_loss
from footsteps.learners.normalization import update_preserving
from footsteps.learners.ppo.builders import make_loss, make_models
from footsteps.learners.ppo.kl import gaussian_kl
from footsteps.learners.ppo.update_stats import gaussian_entropy, value_stats


class PPOLearner(Learner):
    """Thesis Table 7.1's PPO (SB3 style): rewards scaled by the running std of the discounted
    return, GAE, `epochs` passes of shuffled minibatches with gradient-norm clipping, an
    optional KL early stop and KL-adaptive step size, and the observation statistics updated
    from the batch after the update (so a batch is collected and trained on with the same
    statistics). The trust region is measured by the exact KL (footsteps.learners.ppo.kl):
    train/kl after each update, the early stop at 1.5 x target_kl before each minibatch step
    (SB3's convention) and the KL-adaptive step size after each."""

    def __init__(self, cfg, env):
        self.cfg = cfg
        self.models = make_models(cfg, env)
        self.device = torch.device(cfg.device)  # where the collector's batches are (env.backend=warp: cuda)
        self.models.actor.to(self.device)
        self.models.critic.to(self.device)  # the shared ObservationNorm moves with either
        self.policy = self.models.actor
        self.critic = self.models.critic
        self.obs_norm = self.models.obs_norm
        self.loss, self.advantage, self.return_norm = make_loss(cfg, self.policy, self.critic)
        self.return_norm.to(self.device)
        self.mirror_loss = make_mirror_loss(cfg, env, self.models.head.net)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=cfg.algo.lr)
        self.tested_kls: list[float] = []  # the last update's KL tests, in order (diagnostics)
        self.frames_seen = 0  # this run's frames trained on (algo.value_warmup_frames, obs_norm_frames)

    # -- the update -----------------------------------------------------------------------

    def update(self, batch: TensorDictBase, stop) -> dict | None:
        """Returns the loss metrics with the critic's fit to the batch and the policy's entropy,
        or None when `stop` cut it short (nothing changed then)."""
        before = self._training_state()  # restored if a stop request cuts the update short
        self._advantages(batch)
        critic_fit = value_stats(batch)  # the rollout's values, before this update changes the critic
        flat = batch.reshape(-1)
        seen, algo = self.frames_seen, self.cfg.algo
        warming = seen < algo.value_warmup_frames
        result = self._epochs(flat, stop, value_only=warming)
        if result is None:
            self._restore_training_state(before)
            return None
        self.frames_seen += flat.numel()
        result["train/value_warmup"] = float(warming)
        observation = flat.get("observation")
        with torch.no_grad():
            now = self.models.head(observation)  # the updated policy, before the statistics move
        result.update(self.trust_region_stats(flat, now))
        if algo.obs_norm_frames is None or seen < algo.obs_norm_frames:
            result["train/kl_obs_norm"] = self._update_obs_norm(observation, now)
        log_std = self._log_std(flat)
        result["loss/action_std"] = float(log_std.exp().mean())
        return {**result, **critic_fit, "train/policy_entropy": gaussian_entropy(log_std)}

    @torch.no_grad()
    def _update_obs_norm(self, observation: torch.Tensor, before: tuple[torch.Tensor, torch.Tensor]) -> float:
        """Update the observation statistics from the batch (with algo.obs_norm_preserve, the
        networks' input layers re-expressed in them); returns how far that alone moved the
        policy on it from `before` (its loc and scale there; the exact KL, nats): a change
        outside the trust region that train/kl does not see."""
        if self.cfg.algo.obs_norm_preserve:
            update_preserving(self.obs_norm, observation, list(self.models.input_layers))
        else:
            self.obs_norm.update(observation)
        return float(gaussian_kl(*before, *self.models.head(observation)).mean())

    @torch.no_grad()
    def _log_std(self, flat: TensorDictBase) -> torch.Tensor:
        """The policy's log-std per action dim: the learned vector, or with gSDE (whose std
        depends on the state) the mean over the batch's states of log scale(s)."""
        head = self.models.head
        if self.cfg.algo.exploration == "gsde":
            return head(flat.get("observation"))[1].log().mean(0)
        return head.effective_log_std().detach()

    def prepare(self, env) -> None:
        """Warm-start the observation statistics from algo.obs_norm_warmup_frames frames of the
        initial policy, so the first update does not see raw observations."""
        frames = int(self.cfg.algo.obs_norm_warmup_frames)
        if frames <= 0 or not self.obs_norm.enabled:
            return
        steps = max(1, -(-frames // env.batch_size.numel()))
        with torch.no_grad():
            rollout = env.rollout(steps, self.policy, break_when_any_done=False)
        self.obs_norm.update(rollout.get("observation"))
        if self.cfg.algo.exploration == "gsde":
            # gSDE's std scales with the features: start it at arch.init_std on these states
            self.models.head.center_std(rollout.get("observation"), self.cfg.arch.init_std)

    @torch.no_grad()
    def _advantages(self, batch: TensorDictBase) -> None:
        """Scale the rewards (the raw ones kept as reward_raw), then GAE's advantages and targets."""
        batch.set(("next", "reward_raw"), batch.get(("next", "reward")))
        batch.set(
            ("next", "reward"),
            self.return_norm(batch.get(("next", "reward")), batch.get(("next", "done"))),
        )
        self.advantage(batch)

    def _epochs(self, flat: TensorDictBase, stop, value_only: bool = False) -> dict | None:
        """The epochs over shuffled minibatches; value_only (algo.value_warmup_frames): every
        step the value function's alone, as after kl_stop_scope=policy's stop, the policy and
        its Adam moments left as they are."""
        algo = self.cfg.algo
        stats, kl_stopped, steps, value_steps = {}, value_only, 0, 0
        kl_sum, kl_tests = 0.0, 0
        self.tested_kls = []
        value_only_after_stop = value_only or algo.kl_stop_scope == "policy"
        for _ in range(algo.epochs):
            for idx in torch.randperm(flat.numel()).split(algo.minibatch_size):
                if stop:
                    return None
                minibatch = flat[idx]
                if not kl_stopped and algo.target_kl is not None:
                    # As SB3: skip the step on a minibatch the policy has already moved too far on.
                    kl = self.exact_kl(minibatch)
                    kl_sum, kl_tests = kl_sum + kl, kl_tests + 1
                    self.tested_kls.append(kl)
                    kl_stopped = kl > 1.5 * algo.target_kl
                if kl_stopped:
                    if not value_only_after_stop:
                        break
                    self._value_step(minibatch, stats)  # the value function alone
                    value_steps += 1
                    continue
                self._step(minibatch, stats)
                steps += 1
            if kl_stopped and not value_only_after_stop:
                break
        result = {f"loss/{k}": v / max(steps, 1) for k, v in stats.items() if k != "value_only"}
        if kl_tests:
            # the exact KL of the minibatches tested before each step
            result["loss/kl_tested"] = kl_sum / kl_tests
        result["loss/minibatch_steps"] = steps
        if value_only_after_stop:
            result["loss/value_only_steps"] = value_steps
            if value_steps:
                result["loss/loss_critic_value_only"] = stats["value_only"] / value_steps
        result["loss/kl_early_stop"] = float(kl_stopped and not value_only)
        result["loss/lr"] = self.optimizer.param_groups[0]["lr"]
        return result

    def _value_step(self, minibatch: TensorDictBase, stats: dict) -> None:
        """One Adam step on the value loss alone (kl_stop_scope=policy, after the KL stop): the
        policy's parameters get no gradient, so Adam leaves them (and their moments) as they are."""
        loss = self.loss.loss_critic(minibatch)[0].mean()  # the critic only: no actor forward
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.cfg.algo.max_grad_norm)
        self.optimizer.step()
        stats["value_only"] = stats.get("value_only", 0.0) + float(loss.detach())

    def _step(self, minibatch: TensorDictBase, stats: dict) -> None:
        """One Adam step on the clipped objective, the value loss, and the optional entropy and
        mirror terms; adds its metrics to `stats`."""
        algo = self.cfg.algo
        out = self.loss(minibatch)
        loss = out["loss_objective"] + out["loss_critic"]
        if "loss_entropy" in out.keys():
            loss = loss + out["loss_entropy"]
        if self.mirror_loss is not None:
            mirror = self.mirror_loss(minibatch)
            loss = loss + algo.mirror_coef * mirror
            stats["mirror"] = stats.get("mirror", 0.0) + float(mirror.detach())
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.loss.parameters(), algo.max_grad_norm)
        self.optimizer.step()
        if algo.lr_schedule == "kl_adaptive":
            self._adapt_lr(self.exact_kl(minibatch))
        for key in ("loss_objective", "loss_critic", "kl_approx", "clip_fraction", "entropy"):
            if key in out.keys():
                stats[key] = stats.get(key, 0.0) + float(out[key].detach().mean())
        stats["grad_norm"] = stats.get("grad_norm", 0.0) + float(grad_norm)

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
    def exact_kl(self, batch: TensorDictBase, now: tuple[torch.Tensor, torch.Tensor] | None = None) -> float:
        """Mean over `batch` of KL(collecting policy || policy now), in nats over all action dims;
        `now`: the policy's loc and scale on the batch, where the caller has them already."""
        loc, scale = self.models.head(batch.get("observation")) if now is None else now
        return float(gaussian_kl(batch.get("loc"), batch.get("scale"), loc, scale).mean())

    @torch.no_grad()
    def trust_region_stats(
        self, batch: TensorDictBase, now: tuple[torch.Tensor, torch.Tensor] | None = None
    ) -> dict[str, float]:
        """How far this update moved the policy, on the whole batch: the exact KL (train/kl),
        the k3 estimate from the batch's own actions (train/kl_k3, for comparison) and the
        fraction of those actions whose probability ratio left [1 - eps, 1 + eps]. `now` as
        for exact_kl."""
        log_ratio = self._log_ratio(batch)
        ratio = log_ratio.exp()
        eps = self.cfg.algo.clip_epsilon
        return {
            "train/kl": self.exact_kl(batch, now),
            "train/kl_k3": float((torch.expm1(log_ratio) - log_ratio).mean()),
            "train/clip_fraction": float(((ratio - 1).abs() > eps).float().mean()),
            "train/ratio_max": float(ratio.max()),
        }

    def _log_ratio(self, batch: TensorDictBase) -> torch.Tensor:
        # get_dist writes the new loc and scale into what it is given: not into the batch,
        # whose "loc" and "scale" are the collecting policy's (exact_kl reads them).
        log_prob = self.policy.get_dist(batch.select("observation")).log_prob(batch.get("action"))
        return log_prob - batch.get(self.loss.tensor_keys.sample_log_prob)

    # -- state ----------------------------------------------------------------------------

    def _training_state(self) -> dict:
        """A copy of everything an update changes: weights (and observation statistics inside
        them), optimizer moments and step counts, the return normalizer and its running returns."""
        returns = self.return_norm.returns
        return copy.deepcopy(
            {
                "policy": self.policy.state_dict(),
                **self.state_dict(),
                "returns": None if returns is None else returns.clone(),
            }
        )

    def _restore_training_state(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.load_state_dict(state)
        self.return_norm.returns = state["returns"]

    def named_optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"policy_and_critic": self.optimizer}

    def state_dict(self) -> dict:
        return {
            "critic": self.critic.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "return_norm": self.return_norm.state_dict(),
            "frames_seen": self.frames_seen,
        }

    def load_state_dict(self, state: dict) -> None:
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.return_norm.load_state_dict(state["return_norm"])
        self.frames_seen = int(state.get("frames_seen", 0))  # runs saved before it: 0

    def load_weights(self, state: dict) -> None:
        super().load_weights(state)
        self.frames_seen = 0  # init_from: this run's value warm-up and statistics' frames are its own
