"""The baseline a user would otherwise write: dm_control's composer env wrapped by TorchRL.

Shared by the benchmarks. The composer task has the same walker, arena, observables and
timesteps as our env, starts from our env's standing spawn state and terminates (discount 0)
once the root is below FALL_HEIGHT; composer recompiles the MJCF at every reset by default.
"""

from __future__ import annotations

import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from footsteps.sim.model import WALKER_OBSERVABLES  # noqa: E402

FALL_HEIGHT = 0.6  # root z (m) below which the baselines reset


def standing_state(seed: int = 0):
    """Our env's compiled model and one standing spawn state (qpos, act, mocap) from its reset."""
    from footsteps.envs.config import EnvConfig
    from footsteps.envs.footstep_env import FootstepEnv

    base = FootstepEnv(EnvConfig(num_envs=1, num_threads=1), seed=seed)
    base.reset()
    d = base.physics.datas[0]
    state = {
        "qpos": d.qpos.copy(),
        "act": d.act.copy(),
        "mocap_pos": d.mocap_pos.copy(),
        "mocap_quat": d.mocap_quat.copy(),
    }
    hm = base.hm
    base.close()
    return hm, state


def make_composer_task(state: dict | None = None, floor_size=(20.0, 20.0)):
    from dm_control import composer
    from dm_control.locomotion.arenas import floors
    from dm_control.locomotion.walkers import cmu_humanoid

    class FallTask(composer.Task):
        """Stand the walker up; terminate (discount 0) once the root is below FALL_HEIGHT."""

        def __init__(self):
            self._walker = cmu_humanoid.CMUHumanoidPositionControlledV2020()
            self._arena = floors.Floor(size=floor_size)
            self._arena.add_free_entity(self._walker)
            for name in WALKER_OBSERVABLES:
                getattr(self._walker.observables, name).enabled = True
            self.set_timesteps(control_timestep=0.03, physics_timestep=0.005)

        @property
        def root_entity(self):
            return self._arena

        def initialize_episode(self, physics, random_state):
            if state is not None:  # the same standing spawn as our env
                physics.data.qpos[:] = state["qpos"]
                physics.data.act[:] = state["act"]
                physics.data.ctrl[:] = state["act"]
            else:
                self._walker.reinitialize_pose(physics, random_state)

        def _fallen(self, physics) -> bool:
            return float(physics.bind(self._walker.root_body).xpos[2]) < FALL_HEIGHT

        def get_reward(self, physics):
            return 0.0

        def should_terminate_episode(self, physics):
            return self._fallen(physics)

        def get_discount(self, physics):
            return 0.0 if self._fallen(physics) else 1.0

    return FallTask()


def make_composer_torchrl(state: dict | None = None, recompile: bool = True, seed: int = 0):
    """composer.Environment -> TorchRL. DMControlWrapper's type check only admits
    dm_control.rl.control.Environment, so a composer env needs that check relaxed (a one-line
    subclass, what a user would write); everything else is the stock wrapper."""
    import dm_env
    from dm_control import composer
    from torchrl.envs import DMControlWrapper

    class ComposerWrapper(DMControlWrapper):
        def _check_kwargs(self, kwargs):
            if not isinstance(kwargs.get("env"), dm_env.Environment):
                raise TypeError("env must be a dm_env.Environment")

    env = composer.Environment(
        make_composer_task(state),
        random_state=np.random.RandomState(seed),
        strip_singleton_obs_buffer_dim=True,
        recompile_mjcf_every_episode=recompile,
    )
    if state is not None and (env.physics.model.nq != len(state["qpos"]) or env.physics.model.na != len(state["act"])):
        raise RuntimeError("composer model and our model disagree on the walker's state layout")
    return ComposerWrapper(env=env)


def composer_worker(state: dict):  # module level: picklable for ParallelEnv's workers
    return make_composer_torchrl(state)
