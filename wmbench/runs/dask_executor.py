"""Run tasks on a Dask distributed cluster (``--scheduler tcp://HOST:PORT``).

The only module that imports ``dask``/``distributed`` (the ``dask`` extra:
``pip install 'wmbench[dask]'``). Design (docs/scaling.md):

* **Results return to the client, which writes the store.** A task carries its
  inputs (``wmbench.runs.tasks``), a worker computes Arrow tables and sends them
  back, and this process writes each unit once, as with every executor. Workers
  need the package (same versions as the client) and, for ``module:Class``
  observers, the plug-in's module on their ``PYTHONPATH``; they never see the
  store, so no shared file system is needed.
* **Same tasks, same bytes.** The tasks are those of ``SerialExecutor`` and
  ``PoolExecutor``, chunked for the cluster's task slots (``workers``). Every
  computation is batch-invariant and runs on one thread per worker (torch set
  here; BLAS/OpenMP by the nanny's default ``pre-spawn-environ``), so artifacts
  are byte-identical to serial. ``prepare`` refuses workers whose package
  versions differ from the client's.
* **Failures.** A task that raises, or whose worker died (Dask retries it on other
  workers, ``distributed.scheduler.allowed-failures``, then gives up:
  ``KilledWorker``), becomes a ``Failure`` naming it; the other tasks land.
* **Ctrl-C** cancels the outstanding futures on the cluster; units already
  written stay.
* **Unreachable scheduler**: one ``WmbenchError`` after a short connect timeout
  (``WMBENCH_SCHEDULER_TIMEOUT`` seconds, default 5), raised by ``prepare``,
  which ``execute`` calls before anything is written.
"""

from __future__ import annotations

import uuid
import weakref
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from typing import Any

from wmbench.errors import WmbenchError
from wmbench.runs.worker import Failure, run_task, task_failure, warm

CONNECT_TIMEOUT_S = 5.0
WAIT_WORKERS_S = 30.0  # a scheduler that has no worker yet (a job queue still starting them)
SCATTER_BYTES = 1 << 20  # tasks carrying more than this go to the workers by scatter


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise WmbenchError("--scheduler needs Dask: pip install 'wmbench[dask]'") from None
    return distributed


def _timeout(var: str, default: float) -> float:
    from wmbench import environment

    raw = environment.get(var)
    if raw is None:
        return default
    try:
        v = float(raw)
    except ValueError:
        raise WmbenchError(f"{var} must be a number of seconds, got {raw!r}") from None
    if not 0 < v <= 3600:
        raise WmbenchError(f"{var} must be in (0, 3600] seconds, got {raw!r}")
    return v


def check_address(address: str) -> str:
    """'tcp://HOST:PORT' (or another Dask scheme); WmbenchError saying what is wrong."""
    from distributed.comm.addressing import parse_address, parse_host_port

    addr = str(address).strip()
    try:
        scheme, loc = parse_address(addr if "://" in addr else f"tcp://{addr}")
        if scheme in ("tcp", "tls", "ws", "wss", "ucx"):
            parse_host_port(loc)
    except (ValueError, TypeError) as e:
        raise WmbenchError(f"--scheduler {address!r} is not a Dask scheduler address "
                           f"(expected tcp://HOST:PORT): {e}") from None
    return addr


def handshake(address: str, timeout: float) -> None:
    """Connect and exchange Dask's handshake within ``timeout`` seconds, else WmbenchError.

    distributed's own connect bounds the TCP connection by its timeout but then waits for
    the peer's handshake with no bound: something that accepts and never answers (an HTTP
    server) hangs a Client for good. Here the whole exchange has a deadline."""
    import asyncio
    import logging

    from distributed.comm import connect

    _reachable(address, timeout)

    async def shake():
        comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
        await comm.close()

    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        asyncio.run(shake())
    except TimeoutError:
        raise WmbenchError(f"no Dask scheduler answered at {address} within {timeout:g} s "
                           "(something else may listen there); check --scheduler / "
                           "WMBENCH_SCHEDULER") from None
    except Exception as e:  # refused, closed, not Dask's protocol
        raise WmbenchError(f"cannot reach the Dask scheduler at {address} within "
                           f"{timeout:g} s ({_one_line(e)}); start one with `dask "
                           "scheduler`, or check --scheduler / WMBENCH_SCHEDULER") from None
    finally:
        quiet.setLevel(level)


def _reachable(address: str, timeout: float) -> None:
    """A tcp:// scheduler's port accepts connections (else the message of an unreachable
    scheduler, not of a silent one)."""
    import socket

    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, loc = parse_address(address if "://" in address else f"tcp://{address}")
    if scheme != "tcp":
        return
    host, port = parse_host_port(loc)
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as e:
        raise WmbenchError(f"cannot reach the Dask scheduler at {address} within "
                           f"{timeout:g} s ({_one_line(e)}); start one with `dask "
                           "scheduler`, or check --scheduler / WMBENCH_SCHEDULER") from None


_CODE: str | None = None


def code_fingerprint() -> str:
    """A hash of wmbench's source files as they were when this process first asked.

    A long-running worker keeps the modules it imported: after wmbench changes, its
    fingerprint no longer matches a new client's, and ``prepare`` asks for a restart.
    """
    global _CODE
    if _CODE is None:
        import hashlib
        from pathlib import Path

        import wmbench

        root = Path(wmbench.__file__).parent
        h = hashlib.sha256()
        for p in sorted([*root.rglob("*.py"), *root.rglob("*.sql")]):
            h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes())
        _CODE = h.hexdigest()[:16]
    return _CODE


def environment() -> dict[str, str]:
    """What must match between the client and the workers for byte-identical artifacts."""
    from importlib.metadata import PackageNotFoundError, version

    import wmbench
    from wmbench.runs.kinds import versions

    env = {"wmbench": wmbench.__version__, "wmbench code": code_fingerprint()}
    for pkg in ("numpy", "torch", "pyarrow", "scipy"):  # metadata: no import of torch here
        try:
            env[pkg] = version(pkg)
        except PackageNotFoundError:
            env[pkg] = "absent"
    return env | {f"computation {k}": str(v) for k, v in versions().items()}


def _worker_environment() -> str:
    warm()
    import json

    return json.dumps(environment())  # a str: a dict result takes dask seconds to move


def _nbytes(obj: Any, depth: int = 0) -> int:
    """Array bytes a task carries (logs, tensors, training sets); a cheap estimate."""
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if depth > 4 or obj is None or isinstance(obj, str | bytes | int | float | bool):
        return 0
    if isinstance(obj, dict):
        return sum(_nbytes(v, depth + 1) for v in obj.values())
    if isinstance(obj, list | tuple):
        return sum(_nbytes(v, depth + 1) for v in obj[:64]) * max(1, len(obj) // 64)
    fields = getattr(obj, "__dataclass_fields__", None)
    if fields:
        return sum(_nbytes(getattr(obj, f, None), depth + 1) for f in fields)
    return 0


@contextmanager
def _no_gc():
    """Start or stop a Client with the garbage collector held off. distributed's Clients
    share one loop runner whose start and stop hold a lock, and a Client left for the
    collector (one whose connection failed, say) closes itself from a finalizer: run by a
    collection inside another Client's start, that close waits for the lock the start
    holds, forever (seen in tests/runs/test_executors.py). So collect first, at a point
    that holds no lock, and let no collection run inside."""
    import gc

    gc.collect()
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


class DaskExecutor:
    """Tasks on a running Dask cluster; the interface of ``wmbench.runs.execute``."""

    name = "dask"

    def __init__(self, address: str, timeout: float | None = None):
        _import_distributed()
        self.address = check_address(address)
        self.timeout = timeout if timeout is not None else _timeout(
            "WMBENCH_SCHEDULER_TIMEOUT", CONNECT_TIMEOUT_S)
        self._client = None
        self._finalizer = None

    # -- connection ------------------------------------------------------------------
    def prepare(self, units=()) -> None:
        """Connect, wait for a worker, check the workers' versions (before any write)."""
        self._connect()

    def _connect(self):
        if self._client is not None:
            return self._client
        import logging

        from distributed import Client

        handshake(self.address, self.timeout)  # bounded: a server that is not Dask

        quiet = [logging.getLogger(n) for n in ("distributed", "distributed.client",
                                                 "distributed.comm")]
        levels = [lg.level for lg in quiet]
        for lg in quiet:
            lg.setLevel(logging.CRITICAL)
        try:
            with _no_gc():
                client = Client(self.address, timeout=self.timeout, set_as_default=False)
        except Exception as e:  # OSError (refused, timed out), ValueError, TimeoutError
            raise WmbenchError(f"cannot reach the Dask scheduler at {self.address} within "
                               f"{self.timeout:g} s ({_one_line(e)}); start one with `dask "
                               "scheduler`, or check --scheduler / WMBENCH_SCHEDULER"
                               ) from None
        finally:
            for lg, lv in zip(quiet, levels, strict=True):
                lg.setLevel(lv)
        self._finalizer = weakref.finalize(self, client.close)
        self._client = client
        try:
            self._check_workers(client)
        except BaseException:
            self.close()
            raise
        return client

    def _check_workers(self, client) -> None:
        wait = _timeout("WMBENCH_SCHEDULER_WAIT", WAIT_WORKERS_S)
        if not client.nthreads():
            try:
                client.wait_for_workers(1, timeout=wait)
            except Exception:
                raise WmbenchError(f"the Dask scheduler at {self.address} has no workers "
                                   f"(waited {wait:g} s); start some with `dask worker "
                                   f"{self.address} --nthreads 1`") from None
        try:
            theirs = client.run(_worker_environment)
        except Exception as e:
            raise WmbenchError(f"the Dask workers at {self.address} cannot run wmbench "
                               f"({_one_line(e)}); install the same wmbench there") from None
        import json

        mine = environment()
        for worker, raw in theirs.items():
            env = json.loads(raw)
            for k, v in mine.items():
                if env.get(k) != v:
                    fix = ("restart the workers (they keep the code they imported)"
                           if k == "wmbench code" else "give the workers the client's "
                           "environment")
                    raise WmbenchError(f"Dask worker {worker} has {k} {env.get(k)}, this "
                                       f"process {v}: results could differ from a serial "
                                       f"run; {fix}")

    def close(self) -> None:
        if self._finalizer is not None:
            with _no_gc():
                self._finalizer()
        self._client = self._finalizer = None

    @property
    def workers(self) -> int:
        """Task slots of the cluster (worker threads; one per worker is the advice)."""
        client = self._connect()
        return max(1, sum(client.nthreads().values()))

    # -- running ---------------------------------------------------------------------
    def run(self, tasks: Sequence, done: Callable[[Any, list], None],
            tick: Callable[[int], None], started: Callable[[], None] | None = None
            ) -> list[Failure]:
        from distributed import Future, as_completed

        if not tasks:
            if started is not None:
                started()
            return []
        client = self._connect()
        tag = uuid.uuid4().hex[:8]
        big = [i for i, t in enumerate(tasks) if _nbytes(t) > SCATTER_BYTES]
        args: list[Any] = list(tasks)
        if big:  # large inputs go to the workers directly, not inside the task graph
            for i, f in zip(big, client.scatter([tasks[i] for i in big], hash=False),
                            strict=True):
                args[i] = f
        keys = [f"wmbench-{_kind(t)}-{tag}-{i}" for i, t in enumerate(tasks)]
        submitted = client.map(run_task, args, key=keys, pure=False)  # one message
        futures = {f: (t, a) for f, t, a in zip(submitted, tasks, args, strict=True)}
        failures: list[Failure] = []
        try:
            if started is not None:
                started()
            for f in as_completed(list(futures), loop=client.loop):
                t, a = futures.pop(f)
                try:
                    outs = f.result()
                except Exception as e:  # a task's error, its worker's death, a cancel
                    failures.append(_failure(t, e))
                    continue
                finally:
                    f.release()
                    if isinstance(a, Future):
                        a.release()
                done(t, outs)
                tick(t.ticks)
        except BaseException:  # Ctrl-C or a failed write: stop the rest on the cluster
            rest = [*futures, *(a for _, a in futures.values() if isinstance(a, Future))]
            if rest:
                try:
                    client.cancel(rest, force=True)
                except Exception:  # the connection may be gone already
                    pass
            raise
        return failures


def _kind(task) -> str:
    produces = task.produces
    return produces[0].kind if produces else type(task).__name__


def _failure(task, e: BaseException) -> Failure:
    from concurrent.futures import CancelledError

    from distributed import KilledWorker

    if isinstance(e, KilledWorker):
        return Failure(task, "a Dask worker died while running it (Dask gave up after "
                             "retrying it on other workers)")
    if isinstance(e, CancelledError):
        return Failure(task, "the Dask scheduler cancelled it (lost its worker or the "
                             "connection)")
    return task_failure(task, e)


def _one_line(e: BaseException) -> str:
    s = " ".join(str(e).split())
    return s[:200] if s else type(e).__name__
