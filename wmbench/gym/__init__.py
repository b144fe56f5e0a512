"""wmbench as a Gymnasium environment (docs/integrations.md: "A Gymnasium environment").

``wmbench/Track-v0`` is one closed-loop run of a scenario: a policy's commands drive the
plant, the observer's estimate is the observation. Importing this package registers it
(``register_envs``); without importing wmbench, Gymnasium's own ``module:id`` form
imports it first::

    import gymnasium as gym
    env = gym.make("wmbench.gym:wmbench/Track-v0", condition="nominal", observer="ekf")

The only modules of wmbench that import gymnasium (the ``gym`` extra).
"""

from __future__ import annotations

ENV_ID = "wmbench/Track-v0"


def register_envs() -> None:
    """Register ``wmbench/Track-v0`` (its single and its native vector entry points) with
    Gymnasium; a second call does nothing. Also what the ``gymnasium.envs`` entry point
    of pyproject.toml names."""
    import gymnasium

    if ENV_ID in gymnasium.envs.registry:
        return
    gymnasium.register(id=ENV_ID, entry_point="wmbench.gym.env:TrackEnv",
                       vector_entry_point="wmbench.gym.env:TrackVectorEnv",
                       disable_env_checker=False)


register_envs()
