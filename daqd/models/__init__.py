"""Learned models: the dynamics ensemble (DA-QD), the direct model (M-QD), their
training, replay buffer, imagined rollouts, and the surrogates the loop plugs in."""
