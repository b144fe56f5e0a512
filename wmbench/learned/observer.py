"""The learned residual observer behind the observer protocol, and checkpoint loading.

``estimate = anchor + readout(h)``: the anchor (DR or EKF) runs on its own and
never sees the residual. State = the anchor's state under ``anchor.<key>`` plus
the recurrent state ``h`` (B, H) float32; every leaf has the batch axis first, so
forking is ``take_state``. One ``step`` is one batched torch call for all runs.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import torch

from wmbench.errors import WmbenchError
from wmbench.learned.features import features
from wmbench.learned.model import as_stacked_single, check_params, residual_step
from wmbench.learned.zoo import ArchSpec
from wmbench.observers.analytic import EKF, DeadReckoning
from wmbench.observers.protocol import ObserverContext, State
from wmbench.sim.geometry import wrap
from wmbench.vocabulary import PLANTS

ANCHOR = "anchor."


@contextmanager
def one_thread():
    """Run torch on one thread: the online tensors are small, and a second OpenMP thread
    only contends (on a loaded 2-core machine a step took 30 ms instead of 0.2 ms)."""
    n = torch.get_num_threads()
    if n != 1:
        torch.set_num_threads(1)
    try:
        yield
    finally:
        if n != 1:
            torch.set_num_threads(n)


def make_anchor(anchor: str):
    return EKF() if anchor == "ekf" else DeadReckoning()


class ResidualObserver:
    """A trained (or untrained) residual model as a batched, functional observer (on the
    plant layout it was trained on: ``arch.plant``).

    ``arch``: an ArchSpec or its JSON dict; ``params``: the model's tensors (numpy
    arrays or torch tensors, as read by ``wmbench.learned.checkpoints.read_params``).
    """

    plants = PLANTS  # each model runs on the plant layout of its training scenario

    def __init__(self, name: str, arch: ArchSpec | dict, params, dtype: str = "float32"):
        self.name = name
        self.arch = arch if isinstance(arch, ArchSpec) else ArchSpec(**arch)
        self.features = self.arch.feature_names()
        if params is None:
            raise WmbenchError(f"observer {name}: no tensors given (its checkpoint was not read)")
        tensors = {k: (v if isinstance(v, torch.Tensor) else torch.from_numpy(np.asarray(v)))
                   for k, v in params.items()}
        why = check_params(tensors, self.arch, len(self.features))
        if why is not None:
            raise WmbenchError(f"observer {name}: parameters do not fit the model ({why})")
        self.dtype = dtype
        self._np = np.dtype(dtype)
        tdt = torch.float64 if dtype == "float64" else torch.float32
        self.params = {k: v.detach().to(tdt) for k, v in tensors.items()}
        self._P = as_stacked_single(self.params)
        self.anchor = make_anchor(self.arch.anchor)
        from wmbench.sim.plants import layout

        self._angles = np.flatnonzero(layout(self.arch.plant).angles)

    def init(self, pose0: np.ndarray, ctx: ObserverContext) -> State:
        if ctx.plant.layout.id != self.arch.plant:
            raise WmbenchError(f"observer {self.name}: a model of the {self.arch.plant} plant "
                               f"cannot run on the {ctx.plant.layout.id} plant")
        a = self.anchor.init(pose0, ctx)
        state = {ANCHOR + k: v for k, v in a.items()}
        state["h"] = np.zeros((pose0.shape[0], self.arch.hidden), dtype=self._np)
        return state

    def step(self, state, u_odo, z, mask):
        a = {k[len(ANCHOR):]: v for k, v in state.items() if k.startswith(ANCHOR)}
        a, apose = self.anchor.step(a, u_odo, z, mask)
        p_diag = np.diagonal(a["P"], axis1=1, axis2=2) if self.arch.anchor == "ekf" else None
        x = features(u_odo, z, mask, apose, p_diag, self.features, a["dt"][:, None],
                     self._np, self.arch.plant)
        with torch.no_grad(), one_thread():
            h, r = residual_step(self.arch.arch, self._P, torch.from_numpy(state["h"])[None],
                                 torch.from_numpy(x)[None])
        pose = apose + r[0].numpy().astype(np.float64)
        for i in self._angles:  # the unicycle's: heading, index 2
            pose[:, i] = wrap(pose[:, i])
        new = {ANCHOR + k: v for k, v in a.items()}
        new["h"] = h[0].numpy()
        return new, pose
