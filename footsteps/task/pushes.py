"""Random pushes on the root during episodes (env.randomization.push_*; off by default).

Each env waits a uniform push_interval (s), then pushes: a horizontal force of uniform
magnitude up to push_force (N) in a uniform direction, held for push_duration (s), then waits
again; a reset starts the wait anew. The draws come from the env's own random stream at the
moments they are needed, so with pushes off nothing is drawn. The bookkeeping is a few host
integers per env; the forces go to the physics through its root-force path (added to the
balance assist's).
"""

from __future__ import annotations

import numpy as np

from footsteps.task.targets import seconds_to_steps


class PushSchedule:
    def __init__(self, rand, num_envs: int, control_dt: float):
        self.max_force = float(rand.push_force)
        self.duration = seconds_to_steps(rand.push_duration, control_dt)
        low, high = (float(x) for x in rand.push_interval)
        self.interval = (low, high)
        self.dt = control_dt
        self.wait = np.zeros(num_envs, dtype=np.int64)  # unpushed steps before the next push
        self.left = np.zeros(num_envs, dtype=np.int64)  # steps the current push still lasts
        self.force = np.zeros((num_envs, 3))

    @property
    def enabled(self) -> bool:
        return self.max_force > 0

    def _draw_wait(self, rng: np.random.Generator) -> int:
        return max(1, round(rng.uniform(*self.interval) / self.dt))

    def begin(self, ids, rngs) -> None:
        """Envs `ids` start an episode: no push, a fresh wait."""
        for i in ids:
            self.left[i] = 0
            self.force[i] = 0.0
            self.wait[i] = self._draw_wait(rngs[i])

    def step(self, rngs) -> np.ndarray | None:
        """The push force [N, 3] (world frame) over the coming control step, None if no env
        is pushed; advances every env's schedule by one step."""
        ended = self.left == 1
        self.left[self.left > 0] -= 1
        for i in np.flatnonzero(ended):
            self.force[i] = 0.0
            self.wait[i] = self._draw_wait(rngs[i])
        waiting = self.left == 0
        start = waiting & (self.wait <= 0)
        self.wait[waiting & ~start] -= 1
        for i in np.flatnonzero(start):
            rng = rngs[i]
            magnitude = rng.uniform(0.0, self.max_force)
            angle = rng.uniform(-np.pi, np.pi)
            self.force[i] = (magnitude * np.cos(angle), magnitude * np.sin(angle), 0.0)
            self.left[i] = self.duration
        return self.force.copy() if (self.left > 0).any() else None
