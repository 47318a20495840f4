# CrossQ (Bhatt et al. 2024) on algo=sac's learner (footsteps/learners/sac/): no target critics,
# batch renormalization in the critic, Adam beta1 0.5 and the actor updated every third critic
# step, the paper's settings. Everything else is algo=sac's.
defaults:
  - sac
  - _self_

variant: crossq
critic_type: batchrenorm
adam_beta1: 0.5
policy_delay: 3
