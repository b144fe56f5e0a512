"""Dead reckoning plus a small torch GRU correction: a wmbench observer plug-in."""

import numpy as np
import torch

from wmbench.sim.geometry import unicycle_step, wrap


class TinyTorchObserver:
    """DR + r(h), h a GRU over the odometry; keyword arguments: hidden, gain, seed."""

    version = 1  # optional: added to the key, beside the hash of this file's source

    def __init__(self, hidden: int = 8, gain: float = 0.05, seed: int = 0):
        g = torch.Generator().manual_seed(seed)
        self.cell = torch.nn.GRUCell(2, hidden).double()
        self.out = torch.nn.Linear(hidden, 3).double()
        with torch.no_grad():
            for p in [*self.cell.parameters(), *self.out.parameters()]:
                p.copy_(torch.randn(p.shape, generator=g, dtype=torch.float64) * 0.3)
        self.hidden, self.gain = hidden, gain

    def init(self, pose0, ctx):
        B = pose0.shape[0]
        return {"dr": np.array(pose0, dtype=float), "h": np.zeros((B, self.hidden)),
                "dt": np.full(B, ctx.dt)}

    def step(self, state, u_odo, z, mask):
        dr = unicycle_step(state["dr"], u_odo[:, 0], u_odo[:, 1], state["dt"])
        with torch.no_grad():
            h = self.cell(torch.from_numpy(u_odo * state["dt"][:, None]),
                          torch.from_numpy(state["h"]))
            r = self.gain * torch.tanh(self.out(h)).numpy()
        pose = dr + r
        pose[:, 2] = wrap(pose[:, 2])
        return {**state, "dr": dr, "h": h.numpy()}, pose
