"""Which body pairs of the walker touch under near-rest poses: the measurement behind the
self-collision pair set (docs/learning.md, env.termination.self_collision_ignore).

For each action distribution below, `--envs` humanoids start in the stand pose (standing plans,
thesis randomization) and are stepped for `--steps` control steps with height-only termination.
At every step where the root is still 0.6 m above the feet, each pair of walker bodies in contact
is counted once. Printed per pair: the kinematic-tree distance between the two bodies (1 = parent
and child, which MuJoCo never collides; 2 = adjacent but one), the fraction of steps in which it
touches, and the fraction of episodes in which it touched at least once.

    python benchmarks/self_collision_pairs.py              # ~1-2 min on 2 cores
    python benchmarks/self_collision_pairs.py --steps 60 --envs 8
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import torch

warnings.filterwarnings("ignore", category=DeprecationWarning)
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from footsteps.envs.config import EnvConfig, TaskConfig, TerminationConfig  # noqa: E402
from footsteps.envs.factory import make_env  # noqa: E402
from footsteps.sim.model import tree_distance  # noqa: E402
from footsteps.task.planner import PlannerConfig  # noqa: E402

# (name, action offset, action std): the thesis's initial policy (mid-range targets, N(0, 0.5)),
# and stand-offset policies with the noise of experiment=fast and twice that.
DISTRIBUTIONS = (
    ("zero offset, N(0, 0.5)", "zero", 0.5),
    ("stand offset, N(0, 0.075)", "stand", 0.075),
    ("stand offset, N(0, 0.25)", "stand", 0.25),
)


def measure(offset: str, std: float, envs: int, steps: int, seed: int = 0):
    term = TerminationConfig(self_collision=False, max_steps=10_000)
    task = TaskConfig(planner=PlannerConfig(mode_probs={"standing": 1.0}))
    env = make_env(EnvConfig(num_envs=envs, termination=term), task, seed=seed, action_offset=offset)
    base = env.base_env
    hm, model = base.hm, base.hm.model
    names = [model.body(b).name.split("/")[-1] for b in range(model.nbody)]
    rng = np.random.default_rng(seed)
    steps_with, episodes_with = Counter(), Counter()
    upright_steps, episodes = 0, envs
    touched = [set() for _ in range(envs)]
    td = env.reset()
    try:
        for _ in range(steps):
            td["action"] = torch.as_tensor(rng.normal(0.0, std, (envs, 56)), dtype=torch.float32)
            td, td_next = env.step_and_maybe_reset(td)
            done = td["next", "done"].squeeze(-1).numpy()
            for i, data in enumerate(base.physics.datas):
                root = data.xpos[hm.root_body, 2] - base.episode.ground_z[i]
                if done[i] or root < base.cfg.termination.min_root_height:
                    continue
                upright_steps += 1
                pairs = set()
                for c in data.contact[: data.ncon]:
                    g1, g2 = c.geom
                    if hm.walker_geom[g1] and hm.walker_geom[g2]:
                        b1, b2 = sorted((model.geom_bodyid[g1], model.geom_bodyid[g2]))
                        pairs.add((b1, b2))
                steps_with.update(pairs)
                touched[i] |= pairs
            for i in np.flatnonzero(done):
                episodes_with.update(touched[i])
                touched[i] = set()
                episodes += 1
            td = td_next
    finally:
        env.close()
    for t in touched:
        episodes_with.update(t)
    rows = []
    for (b1, b2), n in steps_with.most_common():
        rows.append(
            (
                names[b1],
                names[b2],
                tree_distance(model, b1, b2),
                n / max(upright_steps, 1),
                episodes_with[(b1, b2)] / episodes,
            )
        )
    return rows, upright_steps, episodes


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=100)
    args = parser.parse_args(argv)
    results = {}
    for name, offset, std in DISTRIBUTIONS:
        rows, upright, episodes = measure(offset, std, args.envs, args.steps)
        results[name] = rows
        print(f"\n{name}: {upright} upright steps, {episodes} episodes")
        print(f"  {'body pair':34s} tree dist  steps  episodes")
        for b1, b2, dist, step_frac, ep_frac in rows:
            print(f"  {b1 + ' - ' + b2:34s} {dist:9d}  {step_frac:5.3f}  {ep_frac:8.3f}")
    return results


if __name__ == "__main__":
    main()
