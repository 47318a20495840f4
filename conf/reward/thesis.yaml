# Thesis Eq. 5.1 / Table 5.2. A weight of 0 skips the term; params go to the term function
# (footsteps/rewards/terms.py), e.g. +reward.terms.step.params.hit_scale=0.3 (the + adds a key).
terms:
  grf: {weight: 0.15}
  spd: {weight: 0.15}
  step: {weight: 0.45}
  orient: {weight: 0.05}
  height: {weight: 0.05}
  upper: {weight: 0.05}
  action: {weight: 0.05}
  torque: {weight: 0.05}
height_goal: null   # null: the stand pose's root height
