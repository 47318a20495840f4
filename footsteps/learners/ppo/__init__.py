"""PPO parts: policy and critic builders, normalization, loss and the update step."""
