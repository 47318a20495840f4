# @package _global_
# PPO standing from scratch with a balance assist that fades out (Yu, Turk and Liu 2018's
# curriculum): experiment=fast's trust region with rsl_rl's KL-adaptive step size and statistics
# that follow the data without moving the policy (as experiment=fast_finetune), and a pelvis
# spring that holds the stand pose passively at full strength (1000 N/m, 200 N s/m), full to 200K
# frames, linear to zero at 2.2M. Without the spring PPO stays at ~100 steps of standing; with the
# spring and experiment=fast's settings the policy fell back to it as the spring faded
# (docs/learning.md, third, fourth and nineteenth sessions). With both, the deterministic policy
# without the spring stood the whole 800-step episode at 2.25M frames on seeds 1 and 2 and 2.5M
# on seed 0 (nineteenth session). Run it to 3M frames: algo.total_frames=3000000.
defaults:
  - fast
  - _self_

experiment: fast_assist
algo:
  lr_schedule: kl_adaptive
  obs_norm_preserve: true
task:
  balance_assist:
    stiffness: 1000.0   # N/m of lean: the stand pose held passively (benchmarks/stand_hold.py)
    damping: 200.0      # N s/m of horizontal pelvis velocity
    hold_frames: 200000
    end_frames: 2200000 # the last 800K of 3M frames without it
