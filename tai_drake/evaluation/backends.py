"""Where trials run: in this process, in a pool of spawned processes, or on a Ray cluster.

Every backend gives each worker its own :class:`WorkerContext` (scenario, Drake world, learned model),
built once per worker from a :class:`WorkerSetup` of file paths -- Drake objects do not pickle, and Drake
does not survive ``fork``, so processes are started with ``spawn``. Backends yield results as trials
finish (any order); the caller sorts by trial index, so the table never depends on the backend.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass

from tai_drake.evaluation.trials import (
    TrialFn,
    TrialResult,
    TrialSpec,
    WorkerContext,
    WorkerSetup,
    improvise_trial,
    run_trial,
)

BACKENDS = ("process", "ray")


class BackendError(RuntimeError):
    """A backend cannot be used here (Ray not installed, cluster unreachable); the message says what to do."""


def default_workers() -> int:
    """One worker per core: trials are CPU-bound and single-threaded."""
    return os.cpu_count() or 1


@dataclass(frozen=True)
class InlineBackend:
    """Trials one after another in this process: the reference every parallel backend must agree with."""

    setup: WorkerSetup
    trial_fn: TrialFn = improvise_trial

    def run(self, specs: Sequence[TrialSpec]) -> Iterator[TrialResult]:
        if not specs:
            return
        ctx = WorkerContext.build(self.setup)
        for spec in specs:
            yield run_trial(ctx, spec, self.trial_fn)


# One context per worker process, made by the pool's initializer.
_WORKER: tuple[WorkerContext, TrialFn] | None = None


def _one_blas_thread() -> None:
    """The workers are the parallelism: a worker's numpy keeps to one BLAS thread (two workers with two each
    would contend for the two cores over small matrices)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")


def _init_worker(setup: WorkerSetup, trial_fn: TrialFn) -> None:
    global _WORKER
    _one_blas_thread()
    _WORKER = (WorkerContext.build(setup), trial_fn)


def _run_in_worker(spec: TrialSpec) -> TrialResult:
    assert _WORKER is not None, "worker initializer did not run"
    ctx, fn = _WORKER
    return run_trial(ctx, spec, fn)


@dataclass(frozen=True)
class ProcessBackend:
    """A ``ProcessPoolExecutor`` of ``workers`` spawned processes (one trial in flight per worker)."""

    setup: WorkerSetup
    workers: int
    trial_fn: TrialFn = improvise_trial
    start_method: str = "spawn"

    def run(self, specs: Sequence[TrialSpec]) -> Iterator[TrialResult]:
        if not specs:
            return
        n = max(1, min(self.workers, len(specs)))
        if n == 1:
            yield from InlineBackend(self.setup, self.trial_fn).run(specs)
            return
        ctx = multiprocessing.get_context(self.start_method)
        pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_worker,
                                   initargs=(self.setup, self.trial_fn))
        try:
            pending = {pool.submit(_run_in_worker, s) for s in specs}
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()
        except BaseException:
            # interrupted (Ctrl-C, SIGTERM, the consumer gone): the trials in flight are stopped too, not left
            # running on their own; the finished ones are already logged. The executor has no public way to
            # stop its workers before Python 3.14 (``terminate_workers``).
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


class _TrialActor:
    """A Ray actor: one worker's context, kept between trials."""

    def __init__(self, setup: WorkerSetup, trial_fn: TrialFn):
        _one_blas_thread()
        self.ctx = WorkerContext.build(setup)
        self.trial_fn = trial_fn

    def run(self, spec: TrialSpec) -> TrialResult:
        return run_trial(self.ctx, spec, self.trial_fn)


def import_ray():
    """Ray, or an error saying how to install the optional extra (``pip install -e ".[ray]"``)."""
    try:
        import ray
    except ImportError:
        raise BackendError("the ray backend needs Ray: pip install -e \".[ray]\" (or pip install 'ray>=2.9')") from None
    return ray


@dataclass(frozen=True)
class RayBackend:
    """One Ray actor per worker, each holding its world and model; trials are handed to idle actors.

    ``address``: an existing cluster (``ray.init(address=...)``, e.g. ``auto`` or ``ray://head:10001``);
    None starts a local Ray with ``workers`` CPUs. A Ray already initialised by the caller is used as is.
    """

    setup: WorkerSetup
    workers: int | None = None
    address: str | None = None
    trial_fn: TrialFn = improvise_trial

    def run(self, specs: Sequence[TrialSpec]) -> Iterator[TrialResult]:
        if not specs:
            return
        ray = import_ray()
        from ray.util import ActorPool

        owned = not ray.is_initialized()
        if owned:
            try:
                if self.address:
                    ray.init(address=self.address, log_to_driver=False)
                else:
                    ray.init(num_cpus=self.workers or default_workers(), log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as e:
                raise BackendError(f"cannot start or reach Ray at {self.address or 'a local cluster'}: {e}") from None
        actors = []
        try:
            n = self.workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
            actor_cls = ray.remote(num_cpus=1)(_TrialActor)
            actors = [actor_cls.remote(self.setup, self.trial_fn) for _ in range(min(n, len(specs)))]
            pool = ActorPool(actors)
            yield from pool.map_unordered(lambda a, s: a.run.remote(s), list(specs))
        finally:
            for a in actors:
                ray.kill(a)
            if owned:
                ray.shutdown()


def make_backend(name: str, setup: WorkerSetup, *, workers: int | None = None, address: str | None = None,
                 trial_fn: TrialFn = improvise_trial):
    """The backend called ``name``; raises BackendError when it cannot run here."""
    if name == "process":
        return ProcessBackend(setup, workers or default_workers(), trial_fn)
    if name == "ray":
        import_ray()
        return RayBackend(setup, workers, address, trial_fn)
    raise BackendError(f"unknown backend {name!r} (known: {', '.join(BACKENDS)})")
