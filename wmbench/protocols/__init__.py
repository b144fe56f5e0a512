"""Evaluation protocols: replay, rollouts, closed loop (batched over runs and observers)."""
