"""What training and evaluation both do with a run's config: build its env (with the decoder of a
decoder arch), force one walking mode, roll a policy out deterministically, and film an episode.

Below both footsteps.training and footsteps.evaluation, which never import each other."""
