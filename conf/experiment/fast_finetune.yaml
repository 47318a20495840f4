# @package _global_
# PPO fine-tuning of a policy that already stands or walks (init_from=<checkpoint.pt>, e.g. the
# student of benchmarks/ppo_from_policy.py): experiment=fast with the value function trained
# alone first (the checkpoint's critic may be untrained), statistics that follow the data without
# moving the policy, and a step size held to the trust region. As committed, PPO loses a standing
# policy within 200-300K frames; with these it kept one at 800 steps and took a 195-step one to
# 740 (docs/learning.md, twelfth session).
defaults:
  - fast
  - _self_

experiment: fast_finetune
algo:
  value_warmup_frames: 102400   # 25 batches: the critic learns the policy's returns first
  lr: 3.0e-5                    # kl_adaptive moved it to 1.0-3.4e-5 for a policy that stands
  lr_schedule: kl_adaptive
  obs_norm_preserve: true
