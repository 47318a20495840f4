"""Soft actor-critic on a replay buffer, with a CrossQ variant (algo=sac; conf/algo/sac.yaml).

models.py   the TanhNormal actor over the env's action box and the critics (mlp, layernorm,
            simba, batchrenorm), over one observation normalizer the actor owns
replay.py   the replay buffer (raw observations, the loss's keys only) and its checkpoint file
target_update.py  TorchRL's SoftUpdate with its Polyak average in one foreach call
learner.py  SACLearner: the gradient step on TorchRL's SACLoss / CrossQLoss and SoftUpdate, and
            the Learner interface (update, state_dict, save_files / load_files)
"""

from __future__ import annotations


def make_learner(cfg, env):
    """The SAC / CrossQ learner of cfg.algo over the trainer's env.

    Args:
        cfg: the run's Config: algo (SACConfig: variant, critics, replay, optimizers, alpha,
            mirror_coef), env.observation_keys (mirror loss), arch.init_std / action_bound and
            device (networks, loss and replay buffer go there).
        env: the trainer's TransformedEnv; its "observation" spec sizes the networks and its
            action spec (which must be +-arch.action_bound) is the actor's TanhNormal box.

    Returns:
        A SACLearner on cfg.device: `policy` the actor of learner.build_actor ("observation" ->
        "loc", "scale", "action"), algo.num_critics Q-networks ("observation", "action" ->
        "state_action_value") in a SACLoss (variant=sac, with target critics and SoftUpdate)
        or CrossQLoss (variant=crossq), and a replay buffer of algo.buffer_size transitions.

    Raises:
        ValueError: an algo.variant or algo.critic_type that is not known, critic_type=
            batchrenorm without variant=crossq, algo.mirror_coef > 0 with a decoder arch, an
            algo.target_entropy that is neither "auto" nor a number, algo.num_critics < 1, an
            empty critic_hidden_sizes (or unequal widths for simba), a bad algo.activation, or
            an env action box that is not +-arch.action_bound.
        KeyError: algo.mirror_coef > 0 and an env.observation_keys entry has no mirror map.
    """
    from footsteps.learners.sac.learner import SACLearner

    return SACLearner(cfg, env)


def make_policy(cfg, env):
    """The actor alone, as SACLearner builds it: a checkpoint's "policy" loads into it, and under
    ExplorationType.DETERMINISTIC it returns the tanh of its mean, scaled to the action box.

    The learner's settings are checked first (learner.check_settings), as SACLearner does.

    Args:
        cfg: the run's Config: algo (hidden_sizes, activation, normalize_observations, compile:
            safe tanh only without torch.compile), arch.init_std / action_bound, device.
        env: an env of the run's config; its "observation" and action specs size the actor.

    Returns:
        The ProbabilisticActor of learner.build_actor, freshly initialized, on cfg.device: reads
        "observation", writes "loc" and "scale" (the pre-tanh Normal's parameters) and "action"
        (a TanhNormal sample in the env's action box under ExplorationType.RANDOM); it owns the
        ObservationNorm at its input. No log-probability is written.

    Raises:
        ValueError: an invalid algo.variant / critic_type / target_entropy, critic_type=
            batchrenorm without variant=crossq, a bad algo.activation, or an env action box that
            is not +-arch.action_bound.
    """
    from footsteps.learners.sac.learner import build_actor, check_settings

    check_settings(cfg.algo)
    actor, _ = build_actor(cfg, env)
    return actor.to(cfg.device)
