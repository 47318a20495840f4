# @package _global_
# CrossQ on experiment=fast_sac_forward's task: forward plans 0.8 / standing 0.2 from the first
# frame, with algo=crossq (no target critics, batch renormalization in the critic, Adam beta1 0.5,
# the actor updated every third critic step): the same as experiment=fast_sac_forward
# algo=crossq. Deterministic forward episodes reached 4+ footsteps at 500K and 700K frames on seeds 0 and 1 (fast_sac_forward: 700K
# and 800K), 10+ at 600K and 1.1M, and the whole plan (20 of 20) on seed 0 at 1M
# (docs/learning.md, eighteenth session).
defaults:
  - fast_sac_forward
  - override /algo: crossq   # conf/algo/crossq.yaml: the learner settings
  - _self_

experiment: fast_crossq_forward
