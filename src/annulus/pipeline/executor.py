"""Where parallel work runs: one `concurrent.futures.Executor` for every stage.

- None: in this process, when asked (`--workers 1`);
- a local pool of spawned processes (`local_pool`), started once and kept for every later
  clip and fit (a spawned worker takes seconds to import and load the readers' kernels);
- a Dask cluster through `distributed.Client.get_executor` (`--scheduler`): the same
  `submit`, so the stages cannot tell where they run. Workers read the clips at the paths
  the client gives (a shared file system); only the client writes outputs and the cache.

Work is split the same way on any of them (`annulus.track.run.CHUNK` frames a task), so the
results are those of one process, byte for byte.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

_POOL: dict[int, ProcessPoolExecutor] = {}


def _warm() -> None:
    """A worker's start: import the readers and load their compiled kernels, once."""
    from annulus.track.top.measure import warm_up
    warm_up()


def local_pool(workers: int) -> ProcessPoolExecutor:
    """This process's pool of `workers` processes (a broken one is replaced)."""
    pool = _POOL.get(workers)
    if pool is None or getattr(pool, "_broken", False):
        for old in _POOL.values():
            old.shutdown(cancel_futures=True)
        _POOL.clear()
        pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                   initializer=_warm)
        _POOL[workers] = pool
    return pool


def executor_for(workers: int, client=None) -> Executor | None:
    """The executor of `--workers` and `--scheduler`: the cluster's, else a local pool with
    workers > 1, else None (this process)."""
    if client is not None:
        return client.get_executor(pure=False)
    return local_pool(workers) if workers > 1 else None


def warm(executor: Executor | None) -> Executor | None:
    """The executor for the fits: a cluster's, or a local pool whose workers are already up
    (tracking started them); else None, here (a fresh pool's start-up costs more than the
    fits gain)."""
    if isinstance(executor, ProcessPoolExecutor) and not getattr(executor, "_processes", None):
        return None
    return executor


def later(executor: Executor | None, fn: Callable, *args, **kw) -> Callable[[], Any]:
    """fn(*args, **kw) started on the executor; call the result to wait for it (without an
    executor it is computed then, here)."""
    if executor is None:
        return lambda: fn(*args, **kw)
    return executor.submit(fn, *args, **kw).result


def end_pool(pool: ProcessPoolExecutor) -> None:
    """Shut an interrupted pool down now: its workers ended (not left to finish their runs
    of frames after the command has gone), then joined."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(5)


def end_pools() -> None:
    """Every pool of this process ended now (an interrupted command: ^C, SIGTERM)."""
    for pool in list(_POOL.values()):
        end_pool(pool)
    _POOL.clear()


@atexit.register
def _close_pools() -> None:
    for pool in _POOL.values():
        pool.shutdown(cancel_futures=True)
    _POOL.clear()
