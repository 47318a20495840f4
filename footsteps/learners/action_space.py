"""The policy's action box, checked against the arch's settings (shared by every learner)."""

from __future__ import annotations


def checked_action_spec(cfg, env):
    """The env's action spec, after checking that its box is arch.action_bound."""
    spec = env.action_spec
    bound = float(spec.space.high.max())
    if abs(bound - cfg.arch.action_bound) > 1e-6:
        raise ValueError(
            f"arch.action_bound={cfg.arch.action_bound} but the env's action box is +-{bound}; "
            "for a decoder arch set decoder.max_latent and arch.action_bound alike"
        )
    return spec


def observation_size(env) -> int:
    return env.observation_spec["observation"].shape[-1]
