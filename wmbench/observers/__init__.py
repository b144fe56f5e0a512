"""Predictive state models ("observers") behind one functional, batched protocol."""

from wmbench.observers.protocol import Observer, ObserverContext, State, concat_states, take_state

__all__ = ["Observer", "ObserverContext", "State", "concat_states", "take_state"]
