"""A PPO checkpoint whose policy imitates another checkpoint's (a SAC policy that stands): the
start of a PPO run that asks whether PPO's update keeps a good policy or pulls it back.

Every PPO run here stops at ~100 steps of standing (docs/learning.md); a PPO run that starts
from a policy that stands tells the two readings apart: if PPO's update (its advantages, its
clipped objective, its trust region) is sound, the policy stays standing or improves; if
something in it is biased, it falls back towards the plateau.

The student is `--recipe`'s PPO actor (experiment=fast: a tanh MLP, the stand-pose action map);
its mean is fitted to the teacher's deterministic action by DAgger: the states of each round come
from the student of the round before (the first from the teacher), each with white noise of
`--noise` on the action so the states cover recoveries, and every state is labelled with the
teacher's action. The student's observation statistics are those states'. Then it is saved as
a fresh PPO run's checkpoint (frames 0, an untrained critic) for `init_from=`:

    python benchmarks/ppo_from_policy.py docs/learning/session11/sac-forward-s0-1.5m-checkpoint.pt \
        --out runs/ppo-from-sac
    python benchmarks/learning.py --recipe fast_finetune --modes standing --frames 1000000 --seeds 0 \
        --set init_from=runs/ppo-from-sac/checkpoints/checkpoint.pt --eval-every 100000
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def rollout_states(env, policy, steps: int) -> torch.Tensor:
    """[envs * steps, obs] observations of `policy` (episodes reset as they end)."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = env.rollout(steps, policy, break_when_any_done=False)
    return rollout.get("observation").reshape(-1, rollout.get("observation").shape[-1])


def teacher_actions(teacher, observations: torch.Tensor) -> torch.Tensor:
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        td = TensorDict({"observation": observations}, batch_size=observations.shape[:1])
        return teacher(td).get("action")


def fit(mean_net, observations: torch.Tensor, targets: torch.Tensor, steps: int, batch: int = 512) -> float:
    """Adam on the mean squared error of the student's mean; returns the last 100 steps' mean."""
    params = [p for p in mean_net.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=1e-3)
    losses = []
    for i in range(steps):
        idx = torch.randint(0, observations.shape[0], (batch,))
        loss = (mean_net(observations[idx]) - targets[idx]).square().mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
        if (i + 1) % 1000 == 0:
            print(f"  fit step {i + 1}: mse {sum(losses[-100:]) / 100:.5f}", flush=True)
    return sum(losses[-100:]) / 100


def meaning_differences(teacher: dict, student: dict) -> list[str]:
    """The settings that decide what an observation and an action mean (init_from's, less the
    learner's own and the exploration noise's) where teacher and student differ."""
    from footsteps.training.init_from import init_differences

    skip = ("algo.", "arch.init_std", "arch.min_std")
    return [f"{k}: {a!r} -> {b!r}" for k, a, b in init_differences(teacher, student) if not k.startswith(skip)]


def main(argv=None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("teacher", help="a checkpoint whose policy stands (any algo, arch=simple)")
    parser.add_argument("--out", required=True, help="the new PPO run's folder")
    parser.add_argument("--recipe", default="fast")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=400, help="rollout steps per round, per env")
    parser.add_argument("--fit-steps", type=int, default=3000)
    parser.add_argument("--noise", type=float, default=0.15)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], dest="extra")
    args = parser.parse_args(argv)

    from learning import compose_config, evaluate_unassisted
    from noise_tolerance import NoisyMean

    from footsteps.checkpoint import load_checkpoint
    from footsteps.evaluation.runs import config_from_dict
    from footsteps.learners import make_policy
    from footsteps.rollouts.env import make_env
    from footsteps.rollouts.modes import mode_config
    from footsteps.training.loop import Trainer

    torch.manual_seed(args.seed)
    state = load_checkpoint(args.teacher)
    teacher_cfg, _ = mode_config(config_from_dict(state["config"], args.teacher), "standing", 32, None)
    modes = "task.planner.mode_probs={standing: 1.0, forward: 0.0, backward: 0.0, lateral: 0.0, curved: 0.0}"
    cfg, _ = compose_config(args.recipe, "simple", 1_000_000, args.seed, [modes, *args.extra])
    from omegaconf import OmegaConf

    differences = meaning_differences(state["config"], OmegaConf.to_container(OmegaConf.structured(cfg)))
    if differences:
        raise SystemExit(
            f"{args.teacher}: the teacher's observations or actions mean something else than "
            f"--recipe {args.recipe}'s: {'; '.join(differences)}. Pass the teacher's values with --set."
        )
    trainer = Trainer(cfg, Path(args.out))
    try:
        learner = trainer.learner
        mean_net = learner.models.head.net  # Sequential(obs_norm, MLP): observation -> mean action
        env = make_env(teacher_cfg, seed=args.seed)
        try:
            teacher = make_policy(teacher_cfg, env)
            teacher.load_state_dict(state["policy"])
            teacher.eval()
            low, high = env.action_spec.space.low, env.action_spec.space.high
            observations = torch.empty(0, env.observation_spec["observation"].shape[-1])
            for round_ in range(args.rounds):
                actor = teacher if round_ == 0 else learner.policy
                states = rollout_states(env, NoisyMean(actor, args.noise, low, high, args.seed + round_), args.steps)
                observations = torch.cat([observations, states])
                learner.obs_norm.update(states)  # the statistics of every state so far
                mse = fit(mean_net, observations, teacher_actions(teacher, observations), args.fit_steps)
                evaluation = evaluate_unassisted(cfg, learner.policy, 16, args.seed + 10_000)["standing"]
                print(
                    f"round {round_}: {observations.shape[0]} states, mse {mse:.5f}, student standing "
                    f"{evaluation['episode_length']:.1f} steps (falls {evaluation['fall_rate']:.2f})",
                    flush=True,
                )
        finally:
            env.close()
        path = trainer.save()
    finally:
        trainer.close()
    print(f"saved {path}: init_from={path}")
    return path


if __name__ == "__main__":
    main()
