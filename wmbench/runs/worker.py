"""What runs on a worker, shared by the executors (``execute``, ``dask_executor``).

A neutral module: the executors import it, it imports neither of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from wmbench.errors import WmbenchError


@dataclass
class Failure:
    task: Any
    error: str


SINGLE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def single_thread() -> None:
    """One torch thread in this process (a worker: the workers are the parallelism).

    BLAS/OpenMP read their thread count when they load, so worker processes get
    ``SINGLE_THREAD`` in their environment when they start (``PoolExecutor``; a Dask
    nanny sets the same variables by default).
    """
    import sys

    torch = sys.modules.get("torch")  # not imported yet: it starts with OMP_NUM_THREADS
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def run_task(task) -> list:
    """Worker entry point: the task's outputs, whole units encoded to Parquet bytes here
    (``tasks.encode_whole``) so that the process writing the store only writes."""
    from wmbench.runs.base import encode_whole

    single_thread()
    outs = task.run()
    encode_whole(getattr(task, "produces", ()), outs)
    return outs


def watch_parent(pid: int, every_s: float = 0.5) -> None:
    """A worker process's initializer: exit as soon as the process that started it (``pid``)
    is gone. A client killed by SIGKILL, or by a SIGTERM it could not act on, would
    otherwise leave its workers (and the multiprocessing resource tracker, which lives as
    long as any of them) running with their memory."""
    import os
    import threading
    import time

    def watch() -> None:
        while True:
            time.sleep(every_s)
            if os.getppid() != pid:
                os._exit(1)

    threading.Thread(target=watch, name="wmbench-parent-watch", daemon=True).start()


def warm(torch: bool = True) -> None:
    """Import what tasks need, so that a worker is ready when the first task arrives
    (torch, about 1.3 s of CPU, only where a learned model will run)."""
    if torch:
        import torch as _  # noqa: F401
    single_thread()
    import importlib

    from wmbench.runs.kinds import warm_modules

    for name in warm_modules():  # what every kind's tasks import (Kind.warm)
        importlib.import_module(name)


def task_failure(task, e: BaseException) -> Failure:
    """A task that raised on a worker: the error as one line (a bug gets its type named)."""
    if isinstance(e, WmbenchError):
        return Failure(task, str(e))
    msg = " ".join(str(e).split())[:300]
    return Failure(task, f"{type(e).__name__}: {msg}" if msg else type(e).__name__)


