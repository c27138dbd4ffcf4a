"""Surrogate training: data from the truth simulator, the composite loss, the training loop."""
