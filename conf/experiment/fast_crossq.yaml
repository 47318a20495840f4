# @package _global_
# CrossQ (Bhatt et al. 2024) on experiment=fast_sac's task and budget, the same as
# experiment=fast_sac algo=crossq: no target critics, batch renormalization in the critic, Adam
# beta1 0.5 and the actor updated every third critic step (the paper's settings, in
# conf/algo/crossq.yaml; the gradient steps per frame stay fast_sac's 0.25, so it costs what SAC does).
# Standing, deterministic unassisted evaluations: seed 0 775.6 steps at 100K frames and 800 (every
# episode to the step limit) at 200K; seed 1 619.4 at 200K, 791.9 at 400K and 800 at 600K, where
# fast_sac's three seeds gave 119-444 at 100K and 336-541 at 200K (docs/learning.md, sixteenth and
# seventeenth sessions). Without the balance term, seed 0 evaluated 88-259 at 100-300K.
defaults:
  - fast_sac
  - override /algo: crossq   # conf/algo/crossq.yaml: the learner settings
  - _self_

experiment: fast_crossq
