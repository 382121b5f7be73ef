"""One job runner for ``hsr reproduce``: local worker processes, or a Ray cluster.

Both backends call the same :func:`hsr.reproduce.jobs.run_job` on the same jobs, and each job
seeds itself from its parameters, so the results are identical whichever backend (and however
many workers) ran them. Jobs whose result is cached are not sent anywhere.

- ``local`` (default): a pool of ``workers`` processes (default: one per CPU), started with
  the ``spawn`` method (pybullet and torch state is never forked). ``workers=1`` runs the jobs
  in this process, one after the other.
- ``ray``: one Ray task per job (``num_cpus=1``), on the cluster ``ray.init()`` connects to
  (``RAY_ADDRESS``, or a local one). Install it with ``pip install hsr[ray]``. On a
  multi-machine cluster the cache folder must be on a file system every node sees (train jobs
  write the policies the eval jobs load).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from hsr._io import atomic_write
from hsr.reproduce.jobs import Job, cached_result, result_path, run_job

BACKENDS = ("local", "ray")


def run_jobs(
    jobs: Sequence[Job],
    cache: str | os.PathLike,
    backend: str = "local",
    workers: int | None = None,
    log: Callable[[str], None] | None = None,
) -> list[dict]:
    """Run ``jobs`` (results in the same order), reusing cached results.

    ``log`` receives one line per finished job (default: print to stderr); a failing job
    stops the run with its error once the jobs already running have finished (their results
    are kept in the cache)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    log = log or (lambda line: print(line, file=sys.stderr, flush=True))
    cache = str(cache)
    results: list[dict | None] = [cached_result(cache, j) for j in jobs]
    first: dict[str, int] = {}  # a job listed twice (two roles, one key) runs once
    for i, j in enumerate(jobs):
        first.setdefault(j.key, i)
    todo = [i for i, r in enumerate(results) if r is None and first[jobs[i].key] == i]
    if not todo:
        return results  # type: ignore[return-value]
    n_total, done = len(todo), 0
    start = time.perf_counter()

    def finished(i: int, res: dict) -> None:
        nonlocal done
        results[i] = res
        done += 1
        reps = res.get("repeats") if isinstance(res.get("repeats"), list) else []
        extra = (": " + " ".join(f"{r['success']:.0%}" for r in reps)) if reps else ""
        log(
            f"[{done}/{n_total}] {jobs[i].describe()}{extra} ({res['wall_s']:.0f} s; "
            f"{time.perf_counter() - start:.0f} s elapsed)"
        )

    if backend == "ray":
        _run_ray(jobs, todo, cache, finished)
    elif (workers or os.cpu_count() or 1) == 1 or len(todo) == 1:
        for i in todo:
            finished(i, run_job(jobs[i], cache))
    else:
        _run_local(jobs, todo, cache, workers or os.cpu_count() or 1, finished)
    for i, j in enumerate(jobs):
        if results[i] is None:
            results[i] = results[first[j.key]]
    return results  # type: ignore[return-value]


def _run_local(jobs, todo, cache, workers, finished) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(todo)), mp_context=ctx, initializer=_die_with_parent, initargs=(os.getpid(),)
    )
    with pool:
        pending = {pool.submit(run_job, jobs[i], cache): i for i in todo}
        error = None
        while pending:
            ready, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in ready:
                i = pending.pop(fut)
                exc = fut.exception()
                if exc is not None:
                    if error is None:
                        error = exc
                        for f in pending:  # not started yet: dropped; running ones finish
                            f.cancel()
                    continue
                finished(i, fut.result())
            pending = {f: i for f, i in pending.items() if not f.cancelled()}
        if error is not None:
            raise error


def _die_with_parent(parent: int) -> None:
    """Worker initializer: a worker whose runner is killed (SIGKILL or SIGTERM leave no time to
    shut the pool down) stops too, instead of finishing a job of hours nobody waits for; its
    job resumes from its last checkpoint on the next run. Linux: the kernel signals it
    (PR_SET_PDEATHSIG); elsewhere a thread polls the parent's pid."""
    import signal
    import threading

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0:  # 1 = PR_SET_PDEATHSIG
            if os.getppid() != parent:  # the parent died before prctl took effect
                os._exit(1)
            return
    except (OSError, AttributeError):
        pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _run_ray(jobs, todo, cache, finished) -> None:
    try:
        import ray
    except ImportError as e:
        raise RuntimeError("the ray backend needs Ray: pip install 'hsr[ray]'") from e
    if not ray.is_initialized():
        ray.init(ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(run_job)
    pending = {remote.remote(jobs[i], cache): i for i in todo}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            i = pending.pop(ref)
            res = ray.get(ref)
            # A worker on another node wrote its own disk: keep the result here too.
            if cached_result(cache, jobs[i]) is None:
                text = json.dumps(res, indent=1, sort_keys=True, allow_nan=True)
                atomic_write(result_path(cache, jobs[i]), lambda tmp, text=text: Path(tmp).write_text(text))
            finished(i, res)
