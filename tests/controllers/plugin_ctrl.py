"""Controller plug-ins of the tests: a good one (a proportional tracker of the path's
time-indexed reference) and misbehaving ones, each broken one way."""

import numpy as np


class Tracker:
    """Proportional heading tracker toward the reference sample of step k + lead."""

    def __init__(self, path, v_cmd, n_steps, gain=2.0, lead=5):
        self.xy = path.xy  # (B, N, 2)
        self.v = np.asarray(v_cmd, dtype=float)
        self.gain, self.lead = float(gain), int(lead)

    def init(self, batch):
        return {}

    def _u(self, pose, k):
        j = min(k + self.lead, self.xy.shape[1] - 1)
        g = self.xy[:, j]
        alpha = np.arctan2(g[:, 1] - pose[:, 1], g[:, 0] - pose[:, 0]) - pose[:, 2]
        alpha = np.arctan2(np.sin(alpha), np.cos(alpha))
        return np.stack([self.v, self.gain * alpha], axis=1)

    def act(self, state, pose, k):
        return state, self._u(pose, k)


class Mutating(Tracker):
    def act(self, state, pose, k):
        u = self._u(pose, k)
        pose[:, 0] += 1.0  # writes into its input
        return state, u


class Noisy(Tracker):
    def act(self, state, pose, k):
        return state, self._u(pose, k) + np.random.default_rng().normal(0, 0.1, (len(pose), 2))


class BatchVariant(Tracker):
    def act(self, state, pose, k):
        u = self._u(pose, k)
        u[:, 1] -= u[:, 1].mean()  # a batch statistic
        return state, u


class Raising(Tracker):
    def act(self, state, pose, k):
        if k >= 3:
            raise RuntimeError("boom in act")
        return state, self._u(pose, k)


class WrongShape(Tracker):
    def act(self, state, pose, k):
        return state, self._u(pose, k)[:, :1]


class Nan(Tracker):
    def act(self, state, pose, k):
        u = self._u(pose, k)
        if k >= 2:
            u[0, 1] = np.nan
        return state, u


class ZeroTurn(Tracker):
    """The zero turn command at the commanded speed: the robot drives straight on (the
    baseline a policy must beat; the all-zero command would stand still on the path's
    start, which the cross-track scores as perfect)."""

    def act(self, state, pose, k):
        return state, np.stack([self.v, np.zeros(len(pose))], axis=1)
