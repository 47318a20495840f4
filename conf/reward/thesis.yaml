# Thesis Eq. 5.1 / Table 5.2: the schema's default terms, whose weights have one copy,
# footsteps/rewards/terms.py THESIS_WEIGHTS (grf 0.15, spd 0.15, step 0.45, orient, height,
# upper, action, torque 0.05 each). A weight of 0 skips the term; params go to the term function,
# e.g. reward.terms.step.weight=0.5 +reward.terms.step.params.hit_scale=0.3 (the + adds a key).
# The height term's goal, +reward.terms.height.params.goal=1.1, is the stand pose's root height
# above its soles unless given.
