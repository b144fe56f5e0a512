"""An example controller plug-in (docs/controllers.md).

``HeadingTracker`` steers toward the path sample ``lead`` steps ahead of the time-indexed
reference at the commanded speed: omega = gain * heading error to that point. It is
batch-first (numpy over the B runs, no loop per run), never writes into its inputs and
keeps no batch statistics, so ``wmbench check --controller heading`` passes. It also
offers the time-indexed law policy-coupled rollouts drive (``policy_reference`` and
``policy_law``).
"""

import numpy as np

__all__ = ["HeadingTracker"]


class HeadingTracker:
    """Heading tracker toward the reference sample ``lead`` steps ahead."""

    plants = ("unicycle",)  # the plants it drives (default: the unicycle only)
    version = 1  # adds to the code fingerprint (the source hash stays in the key)

    def __init__(self, path, v_cmd, n_steps, gain=2.0, lead=5):
        self.xy = path.xy  # (B, N, 2) the runs' reference paths
        self.v = np.asarray(v_cmd, dtype=float)  # (B,) commanded speeds
        self.n_steps, self.gain, self.lead = int(n_steps), float(gain), int(lead)

    def init(self, batch):
        return {}  # stateless: a dict of (B, ...) arrays otherwise

    def policy_reference(self):
        """(B, T, 3): the goal point of every step and the commanded speed."""
        j = np.minimum(np.arange(self.n_steps) + self.lead, self.xy.shape[1] - 1)
        goals = self.xy[:, j]
        return np.concatenate([goals, np.broadcast_to(self.v[:, None, None],
                                                      (*goals.shape[:2], 1))], axis=-1)

    def policy_law(self, rows, pose):
        """The command (n, 2) from reference rows (n, 3) and the poses seen (n, 3)."""
        alpha = np.arctan2(rows[:, 1] - pose[:, 1], rows[:, 0] - pose[:, 0]) - pose[:, 2]
        alpha = np.arctan2(np.sin(alpha), np.cos(alpha))
        return np.stack([rows[:, 2], self.gain * alpha], axis=1)

    def act(self, state, pose, k):
        j = min(k + self.lead, self.xy.shape[1] - 1)
        rows = np.concatenate([self.xy[:, j], self.v[:, None]], axis=1)
        return state, self.policy_law(rows, pose)
