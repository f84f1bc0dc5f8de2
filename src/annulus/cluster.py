"""annulus-drop's work on a Dask cluster (`annulus-drop ... --scheduler ADDRESS`).

The unit of tracking work is the one the local processes run (`annulus.track.run`): each
clip is planned on a worker (`plan_clip`: read up to its first readable frame), its frame
ranges are measured as separate tasks (`_run_job` of a `_Job`, one per `CHUNK` frames, the
split a local run makes, so the results are the same), and one more task puts them together
(`track_plan`). Every clip of every drop is planned before any is waited for,
so a campaign keeps all the cluster's workers busy; fits and diagnoses are submitted as soon
as each drop's tracks are fused.

Workers read the clips at the paths the client gives: the footage must be at the same paths
on every worker (a shared file system). Only the client writes: outputs and the stage cache
(`annulus.cache`), so a stage computed on a worker is cached as if it were computed locally.
"""

from __future__ import annotations

from pathlib import Path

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


def submit_plan(client, folder: str | Path, spec, workers: int):
    """The future of the clip's ClipPlan (`annulus.track.run.plan_clip`)."""
    import annulus.track.run as track_run

    # always split (any workers > 1 does): the cluster measures the runs of frames in parallel
    return client.submit(track_run.plan_clip, str(folder), spec, max(workers, 2), pure=False)


def submit_rest(client, plans: dict, specs: dict, model) -> dict:
    """For each finished plan (keyed as `plans`), its jobs and the task that joins them: the
    futures of the ClipTracks, same keys. A failed plan is its own result (it raises)."""
    from distributed import as_completed

    import annulus.track.run as track_run

    tag_of = {f.key: t for t, f in plans.items()}
    out = {}
    with client.as_current():
        for fut in as_completed(list(plans.values())):
            tag = tag_of[fut.key]
            if fut.status != "finished":
                out[tag] = fut
                continue
            jobs = fut.result().jobs
            parts = client.map(track_run._run_job, list(jobs), pure=False) if jobs else []
            out[tag] = client.submit(track_run.track_plan, fut, specs[tag], model, *parts,
                                     pure=False)
    return out


def track_clip(client, folder: str | Path, spec, model, workers: int):
    """One clip's ClipTrack computed on the cluster (as `track_run.track_clip`)."""
    plans = {0: submit_plan(client, folder, spec, workers)}
    return submit_rest(client, plans, {0: spec}, model)[0].result()
