"""SACLearner: soft actor-critic (or CrossQ) behind the Learner interface, on TorchRL's losses.

One `update(batch, stop)` per collected batch: the batch goes into the replay buffer (raw
observations), the observation statistics take it in, and then, once `warmup_frames` have been
collected, utd_ratio gradient steps per collected frame follow (the fraction carries over to the
next batch). Their batches are drawn SAMPLE_CHUNK at a time (one uniform draw, split). A
gradient step takes `batch_size` transitions and computes

  critic  SACLoss.qvalue_v2_loss (target critics, min over the ensemble, minus alpha log pi) or
          CrossQLoss.qvalue_loss (no target critics: the current and next state-action batches go
          through the critics in one forward pass, so batch renormalization sees both);
  actor   every policy_delay-th step: actor_loss (critics detached) and alpha_loss on its
          log-probabilities (alpha fixed when fixed_alpha), plus algo.mirror_coef x the
          mirror-symmetry loss (footsteps.learners.mirror) of its deterministic action when
          mirror_coef > 0 (arch=simple: the actor's own joint targets);

with the critic ensemble evaluated by critic_loop.CriticLoop (a plain loop; torch.vmap with
algo.critic_vmap=true), then one backward pass through their sum and each network's optimizer,
and (sac only) SoftUpdate, target <- (1 - tau) target + tau critic (in one foreach call: target_update.py).

Bootstrapping is masked by ("next", "terminated") (a fall), never by "done": a truncated episode
(the step limit) bootstraps from its last state, as TorchRL's TD(0) estimator does with these keys.
"""

from __future__ import annotations

import math
import time
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.objectives import CrossQLoss, SACLoss

import footsteps.learners.sac.models as models
from footsteps.learners.action_space import checked_action_spec
from footsteps.learners.base import Learner
from footsteps.learners.mirror import MirrorLoss, make_mirror_loss
from footsteps.learners.sac.critic_loop import LoopedCrossQLoss, LoopedSACLoss
from footsteps.learners.sac.replay import Replay
from footsteps.learners.sac.target_update import ForeachSoftUpdate

VARIANTS = ("sac", "crossq")
SAMPLE_CHUNK = 16  # gradient steps whose batches are drawn from the buffer at once (4,096 transitions)
# The loss state entries that are settings of the run (algo.gamma, target_entropy, init_alpha).
LOSS_SETTINGS = ("_value_estimator.gamma", "_target_entropy", "alpha_init")


def skip_missing_pandas_lookup() -> None:
    """tensordict 0.14.3's TensorDict.from_any, which every TensorDictModule calls on each output
    tensor, ends in importlib.util.find_spec("pandas"); without pandas installed that scans
    sys.path each time (about 0.4 ms, 7 calls per gradient step: some 8% of a step here).
    Marking the absent module as absent in sys.modules (Python's documented import block) makes
    that lookup immediate; `import pandas` fails as it did. Nothing changes when pandas is
    installed."""
    import importlib.util
    import sys

    if "pandas" not in sys.modules and importlib.util.find_spec("pandas") is None:
        sys.modules["pandas"] = None


def check_settings(algo) -> None:
    """What this learner cannot run, as errors that say the fix (footsteps/config_checks.py
    checks the value ranges at start)."""
    if algo.variant not in VARIANTS:
        raise ValueError(f"algo.variant must be one of {list(VARIANTS)}, got {algo.variant!r}")
    if algo.critic_type not in models.CRITIC_TYPES:
        raise ValueError(f"algo.critic_type must be one of {list(models.CRITIC_TYPES)}, got {algo.critic_type!r}")
    if algo.critic_type == "batchrenorm" and algo.variant != "crossq":
        raise ValueError(
            "algo.critic_type=batchrenorm needs algo.variant=crossq: target critics would average "
            "the batch-renorm running statistics (and its integer step counter); with variant=sac "
            "use critic_type=mlp, layernorm or simba"
        )
    target_entropy(algo.target_entropy, 1)


def target_entropy(value, action_dim: int) -> float:
    """algo.target_entropy: "auto" is -action_dim (Haarnoja et al. 2018), else the number."""
    if value == "auto":
        return -float(action_dim)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"algo.target_entropy must be 'auto' or a number, got {value!r}") from None


def unbatched_action_spec(env):
    return getattr(env, "action_spec_unbatched", None) or env.action_spec


def build_actor(cfg, env, safe_tanh: bool | None = None):
    """The policy of this learner over `env` (make_policy and the learner share it).

    Args:
        cfg: the run's Config: algo.hidden_sizes / activation / normalize_observations / compile
            and arch.init_std / action_bound are read.
        env: the env; env.action_spec is checked against arch.action_bound, its unbatched action
            spec (action_spec_unbatched) is the actor's box and observation_spec["observation"]
            gives the input width.
        safe_tanh: TanhNormal's safe_tanh; None: on unless algo.compile (it breaks torch.compile).

    Returns:
        (actor, obs_norm) of models.make_actor, on the CPU (callers move it to cfg.device): a
        ProbabilisticActor "observation" -> "loc", "scale", "action" (TanhNormal over the env's
        box) and the ObservationNorm at its input.

    Raises:
        ValueError: the env's action box is not +-arch.action_bound, or algo.activation is not
            tanh / relu / elu.
    """
    algo = cfg.algo
    checked_action_spec(cfg, env)  # the box is arch.action_bound, as for every learner
    spec = unbatched_action_spec(env)
    if safe_tanh is None:
        safe_tanh = not algo.compile  # TorchRL's safe tanh breaks torch.compile
    return models.make_actor(
        env.observation_spec["observation"].shape[-1],
        spec,
        algo.hidden_sizes,
        algo.activation,
        cfg.arch.init_std,
        algo.normalize_observations,
        safe_tanh=safe_tanh,
    )


def deterministic_action(actor, action_spec, device=None):
    """observation -> the actor's deterministic action, with gradients to the actor's parameters.

    What the actor returns under ExplorationType.DETERMINISTIC (TanhNormal's deterministic
    sample: the tanh of the pre-tanh "loc", scaled into the box [low, high]), computed straight
    from the actor's network (ObservationNorm, MLP, NormalParamExtractor: raw observations in)
    rather than through the distribution, so that it is differentiable and reads nothing else.
    """
    net = actor.module[0].module  # make_actor's Sequential: "observation" -> ("loc", "scale")
    low, high = models.action_box(action_spec)
    center, half = ((high + low) / 2).to(device), ((high - low) / 2).to(device)

    def mean(observation: torch.Tensor) -> torch.Tensor:
        loc, _ = net(observation)
        return center + half * torch.tanh(loc)

    return mean


def sac_mirror_loss(cfg, env, actor, action_spec, device=None) -> MirrorLoss | None:
    """The mirror-symmetry loss of algo.mirror_coef > 0 on the actor's deterministic action
    (make_mirror_loss), else None; the replay buffer's raw observations are what it mirrors.

    Raises:
        ValueError: a decoder arch (a LowLevelDecoder among env's transforms): its loss compares
            decoded joint targets, whose proprioception ("decoder_proprio") the replay buffer
            does not store.
    """
    loss = make_mirror_loss(cfg, env, deterministic_action(actor, action_spec, device))
    if loss is not None and loss.decoder is not None:
        raise ValueError(
            f"algo.mirror_coef={cfg.algo.mirror_coef} with a decoder arch: algo=sac's mirror loss "
            "needs arch=simple (the replay buffer does not store the decoder's proprioception that "
            "a latent's mirror loss decodes with); use arch=simple or algo=ppo, or set algo.mirror_coef=0"
        )
    return loss


class SACLearner(Learner):
    """SAC / CrossQ with a replay buffer (footsteps/learners/sac/)."""

    def __init__(self, cfg, env):
        algo = self.algo = cfg.algo
        check_settings(algo)
        skip_missing_pandas_lookup()
        self.device = torch.device(cfg.device)
        self.actor, self.obs_norm = build_actor(cfg, env)
        self.actor.to(self.device)
        self.policy = self.actor
        spec = unbatched_action_spec(env)
        critics = self._make_critics(env.observation_spec["observation"].shape[-1], spec.shape[-1])
        self.loss = self._make_loss(critics, spec)
        self.mirror_loss = sac_mirror_loss(cfg, env, self.actor, spec, self.device)
        self.target_updater = ForeachSoftUpdate(self.loss, tau=algo.tau) if algo.variant == "sac" else None
        self._make_optimizers()
        self.replay = Replay(algo.buffer_size, algo.batch_size, device=self.device)
        self.gradient_steps = 0  # critic steps, cumulative
        self.actor_steps = 0
        self.step_debt = 0.0  # gradient steps owed: the fraction of utd_ratio * frames carried on
        self._compiled_step = torch.compile(self._step) if algo.compile else self._step

    def _make_critics(self, observation_dim: int, action_dim: int):
        """The ensemble of algo.num_critics Q-networks, sharing the actor's observation statistics."""
        algo = self.algo
        return models.make_critics(
            self.obs_norm,
            observation_dim,
            action_dim,
            algo.num_critics,
            algo.critic_type,
            algo.critic_hidden_sizes,
            algo.activation,
            algo.renorm_momentum,
            algo.renorm_warmup_steps,
        )

    def _make_loss(self, critics, spec) -> SACLoss | CrossQLoss:
        """SACLoss (with delayed target critics) or CrossQLoss, its TD(0) estimator, on the device."""
        algo = self.algo
        common = dict(
            num_qvalue_nets=algo.num_critics,
            loss_function="l2",
            alpha_init=algo.init_alpha,
            fixed_alpha=algo.fixed_alpha,
            target_entropy=target_entropy(algo.target_entropy, spec.shape[-1]),
            action_spec=spec,
            deactivate_vmap=not algo.critic_vmap,
        )
        # critic_vmap=false: TorchRL's losses with the ensemble as a plain loop (critic_loop.py)
        if algo.variant == "sac":
            loss = LoopedSACLoss(self.actor, critics, delay_qvalue=True, **common)
        else:
            loss = LoopedCrossQLoss(self.actor, critics, **common)
        loss.make_value_estimator(gamma=algo.gamma)
        loss.to(self.device)
        return loss

    def _make_optimizers(self) -> None:
        """An Adam per network (actor, critics) and, unless fixed_alpha, one for log alpha."""
        algo = self.algo
        self.actor_params = [p for p in self.actor.parameters() if p.requires_grad]
        self.critic_params = [
            p
            for p in self.loss.qvalue_network_params.values(True, True)
            if isinstance(p, torch.nn.Parameter) and p.requires_grad
        ]
        self.optimizers = {
            "actor": self._adam(self.actor_params, algo.actor_lr),
            "critic": self._adam(self.critic_params, algo.critic_lr),
        }
        if not algo.fixed_alpha:
            self.optimizers["alpha"] = self._adam([self.loss.log_alpha], algo.alpha_lr)

    def _adam(self, params, lr: float) -> torch.optim.Adam:
        algo = self.algo
        return torch.optim.Adam(params, lr=lr, betas=(algo.adam_beta1, 0.999), fused=True if algo.fused_adam else None)

    # -- one gradient step ----------------------------------------------------------------------

    def _clip(self, params) -> None:
        if self.algo.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(params, self.algo.max_grad_norm)

    def _step(self, td: TensorDictBase, update_actor: bool) -> dict[str, torch.Tensor]:
        """The losses on `td`, one backward pass through their sum, the optimizers' steps.

        One backward serves all three losses (as TorchRL's sota SAC does): the actor loss reads
        the critics through detached parameters and the alpha loss detached log-probabilities,
        so each loss's gradient reaches its own network only, and the actor is scored by the
        critics as they were before this step's critic update. The mirror term (mirror_coef > 0)
        reads the actor's network alone, so it too reaches the actor only, in the actor step.
        """
        if self.algo.variant == "sac":
            critic_loss, _ = self.loss.qvalue_v2_loss(td)
        else:
            critic_loss, _ = self.loss.qvalue_loss(td)
        out = {"critic": critic_loss.detach()}
        total = critic_loss
        if update_actor:
            alpha = self.loss.log_alpha.detach().exp()
            actor_loss, meta = self.loss.actor_loss(td)
            log_prob = meta["log_prob"]
            alpha_loss = self.loss.alpha_loss(log_prob).mean()
            total = total + actor_loss
            if "alpha" in self.optimizers:
                total = total + alpha_loss
            if self.mirror_loss is not None:  # the actor's gradient only, like actor_loss
                mirror = self.mirror_loss(td)
                total = total + self.algo.mirror_coef * mirror
                out["mirror"] = mirror.detach()
            entropy = -log_prob.mean()
            # actor loss = mean(alpha log pi - min_i Q_i(s, a~pi)): Q's batch mean, for free
            out.update(
                actor=actor_loss.detach(),
                alpha_loss=alpha_loss.detach(),
                entropy=entropy,
                q_mean=-alpha * entropy - actor_loss.detach(),
                alpha=alpha,
            )
        for opt in self.optimizers.values():
            opt.zero_grad(set_to_none=True)
        total.backward()
        self._clip(self.critic_params)
        self.optimizers["critic"].step()
        if update_actor:
            self._clip(self.actor_params)
            self.optimizers["actor"].step()
            if "alpha" in self.optimizers:
                self.optimizers["alpha"].step()
        return out

    def gradient_step(self, td: TensorDictBase) -> dict[str, torch.Tensor]:
        """One critic step (and, every policy_delay-th, an actor and alpha step) on `td`, then
        (sac) the target critics' soft update."""
        td = td.to(self.device)
        if self.algo.reward_scale != 1.0:
            td.set(("next", "reward"), td.get(("next", "reward")) * self.algo.reward_scale)
        self.gradient_steps += 1
        update_actor = self.gradient_steps % self.algo.policy_delay == 0
        out = self._compiled_step(td, update_actor)
        if update_actor:
            self.actor_steps += 1
        if self.target_updater is not None:
            self.target_updater.step()
        return out

    # -- the Learner interface ------------------------------------------------------------------

    def update(self, batch: TensorDictBase, stop) -> dict[str, float]:
        """Add `batch` to the replay buffer, update the observation statistics from it, then run
        the gradient steps it buys (none before warmup_frames have been collected).

        `stop` is checked between gradient steps. Unlike the base interface's None, a stop here
        returns the metrics of the steps done so far: the batch stays in the buffer (collected
        transitions are not collected again on resume) and the steps it still bought are kept
        in `step_debt`, so the run resumed from the checkpoint written next does them with its
        first batch and the overall UTD ratio is unchanged.
        """
        algo = self.algo
        frames = self.replay.extend(batch)
        self.obs_norm.update(batch.get("observation").to(self.device))
        metrics: dict[str, float] = {}
        if self.replay.added >= algo.warmup_frames:
            owed = self.step_debt + algo.utd_ratio * frames
            steps = int(math.floor(owed + 1e-9))
            self.step_debt = owed - steps
            done, logs, batches = 0, [], []
            start = time.perf_counter()
            for _ in range(steps):
                if stop:
                    break
                if not batches:
                    batches = self.replay.sample_batches(min(SAMPLE_CHUNK, steps - done))
                logs.append(self.gradient_step(batches.pop()))
                done += 1
            elapsed = time.perf_counter() - start
            self.step_debt += steps - done
            metrics.update(summarize(logs))
            if done:
                metrics["time/updates_per_s"] = done / max(elapsed, 1e-9)
            if done < steps:
                metrics["train/stopped_early"] = 1.0
        metrics["train/replay_size"] = float(len(self.replay))
        metrics["train/gradient_steps"] = float(self.gradient_steps)
        return metrics

    def named_optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return dict(self.optimizers)

    def settings_state(self) -> dict[str, torch.Tensor]:
        """The loss module's buffers that hold algo settings: gamma, the target entropy, the
        initial temperature (log_alpha itself is learned)."""
        buffers = self.loss.state_dict(keep_vars=True)  # the tensors themselves, not copies
        return {key: buffers[key] for key in LOSS_SETTINGS if key in buffers}

    def load_weights(self, state: dict[str, Any]) -> None:
        super().load_weights(state)
        self.step_debt = 0.0  # gradient steps the other run owed its own replay buffer

    def state_dict(self) -> dict[str, Any]:
        return {
            "variant": self.algo.variant,
            "loss": self.loss.state_dict(),  # actor, critics, target critics, log_alpha, ...
            "optimizers": {name: opt.state_dict() for name, opt in self.optimizers.items()},
            "gradient_steps": self.gradient_steps,
            "actor_steps": self.actor_steps,
            "step_debt": self.step_debt,
            "replay": self.replay.state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        from footsteps.checkpoint import CheckpointError

        if state.get("variant") != self.algo.variant:
            raise CheckpointError(
                f"the checkpoint's learner is variant {state.get('variant')!r}, this run is "
                f"algo.variant={self.algo.variant!r}: resume with the run's own algo settings"
            )
        missing = sorted(set(self.optimizers) - set(state["optimizers"]))
        if missing:
            raise CheckpointError(
                f"the checkpoint has no state for the {missing} optimizer(s) "
                "(algo.fixed_alpha changed?): resume with the run's own algo settings"
            )
        self.loss.load_state_dict(state["loss"])
        for name, opt in self.optimizers.items():
            opt.load_state_dict(state["optimizers"][name])
        self.gradient_steps = int(state["gradient_steps"])
        self.actor_steps = int(state["actor_steps"])
        self.step_debt = float(state["step_debt"])

    def save_files(self, folder) -> None:
        self.replay.save(folder)

    def load_files(self, folder, state: dict[str, Any]) -> None:
        self.replay.load(folder, state["replay"])


def summarize(logs: list[dict[str, torch.Tensor]]) -> dict[str, float]:
    """Means over the gradient steps of this update (actor terms over the actor steps)."""
    names = {
        "critic": "loss/critic",
        "actor": "loss/actor",
        "alpha_loss": "loss/alpha",
        "alpha": "train/alpha",
        "entropy": "train/entropy",
        "q_mean": "train/q_mean",
        "mirror": "loss/mirror",
    }
    out = {}
    for key, name in names.items():
        values = [log[key] for log in logs if key in log]
        if values:
            out[name] = torch.stack(values).float().mean().item()
    return out
