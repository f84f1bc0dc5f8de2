"""annulus-drop's Dask cluster (`annulus-drop ... --scheduler ADDRESS`): the connection.

The work itself runs through the client's `concurrent.futures` executor
(`annulus.pipeline.executor.executor_for`), the same stages and the same split into tasks
as a local run (`annulus.pipeline`), so the results are the same. Each clip is planned on
the client (its first frames), its runs of `annulus.track.run.CHUNK` frames measured on the
workers, and the fits of each drop after them.

Workers read the clips at the paths the client gives: the footage must be at the same paths
on every worker (a shared file system). Only the client writes: outputs and the stage cache
(`annulus.cache`), so a stage computed on a worker is cached as if it were computed locally.
"""

from __future__ import annotations

from annulus.errors import InputError

CONNECT_TIMEOUT_S = 10.0


def connect(address: str, timeout_s: float = CONNECT_TIMEOUT_S):
    """A `distributed.Client` on the scheduler at `address`; InputError (one line) when it
    cannot be reached within `timeout_s`."""
    try:
        import dask
        from distributed import Client
    except ImportError:
        raise InputError("needs dask[distributed] (pip install 'dask[distributed]')",
                         field="--scheduler") from None
    try:
        with dask.config.set({"distributed.comm.timeouts.connect": f"{timeout_s}s"}):
            return Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except Exception as e:  # noqa: BLE001 - any failure to connect is the address's fault
        why = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise InputError(f"cannot connect to a Dask scheduler at {address!r} ({why})",
                         field="--scheduler") from None
