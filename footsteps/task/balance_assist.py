"""Balance assist: a virtual horizontal spring on the pelvis that keeps the centre of mass over
the feet, faded out over training.

Standing still is passively unstable for this model: the two ankles' stiffness, 2 x (kp 120 +
spring 10) = 260 N m/rad, is far below the toppling stiffness m g h, about 650 N m/rad
(docs/learning.md), so any pose the policy holds falls within about 100 control steps, and PPO
must find a high-gain balance feedback from falls that come 3 s after their cause. Yu, Turk and
Liu 2018 ("Learning symmetric and low-energy locomotion", the paper of the mirror loss) train
with a virtual assistant instead: a PD controller on the pelvis whose gain a curriculum lowers to
zero, so that each stage is only a little less stable than the last. This is its balance part.

The force, applied at the pelvis, is -k * lean - d * v: lean is how far the whole body's centre
of mass is from the midpoint of the soles, horizontally, and v the pelvis' horizontal velocity.
It is held over each control step (xfrc_applied). A torque on the pelvis was tried first: the
pelvis' small inertia makes any useful damping unstable at the 0.03 s control step. The scale is
1 before `hold_frames`, falls linearly to 0 at `end_frames`, and is 0 after (schedule
`frames`), or (schedule `success`, Yu et al.'s own curriculum) it drops by `step` each time
the policy's mean episode length at the current scale, over its latest `min_episodes` ended
episodes (or a few more: whole updates), reaches `success_length` steps, and is 0 from
`end_frames` on. Stiffness and damping 0 turn
it off (the default). Evaluation and videos always run without it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class BalanceAssist:
    """task.balance_assist: pelvis force gains at full scale and the frames of the fade-out."""

    stiffness: float = 0.0  # N / m of lean; 0 (and damping 0): off
    damping: float = 0.0  # N s / m of horizontal pelvis velocity
    hold_frames: float = 0.0  # full strength until here
    end_frames: float = 0.0  # zero from here on
    schedule: str = "frames"  # frames: linear fade by frames | success: lowered as the policy succeeds
    success_length: float = 600.0  # success: mean episode length [steps] that lowers the scale
    step: float = 0.05  # success: how much each success lowers it
    min_episodes: int = 32  # success: ended episodes the mean is taken over

    def __post_init__(self):  # the checks live in footsteps.section_checks, run by config_checks with every other
        from footsteps.section_checks import balance_assist_problems, raise_problems

        raise_problems(balance_assist_problems(self, SCHEDULES))

    @property
    def enabled(self) -> bool:
        return self.stiffness > 0 or self.damping > 0

    def scale(self, frames: float, level: float = 1.0) -> float:
        """The assist's strength in [0, 1] after `frames` collected frames; `level` is the
        success schedule's current scale (footsteps.training.assist_level.AssistLevel.value)."""
        if not self.enabled or frames >= self.end_frames:
            return 0.0
        if self.schedule == "success":
            return level
        if frames < self.hold_frames:
            return 1.0
        return (self.end_frames - frames) / (self.end_frames - self.hold_frames)


SCHEDULES = ("frames", "success")


def assist_force(com, feet, velocity, stiffness: float, damping: float):
    """[N, 3] world-frame force on the pelvis: -stiffness * lean - damping * velocity, horizontal.

    `com` [N, 3]: the whole body's centre of mass; `feet` [N, 2, 3]: the sole points;
    `velocity` [N, 3]: the pelvis' linear velocity, all in the world frame.
    """
    lean = com - (feet[:, 0] + feet[:, 1]) / 2
    force = -stiffness * lean - damping * velocity
    force[..., 2] = 0.0  # horizontal: it balances, it does not carry weight
    return force
