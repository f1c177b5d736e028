"""Where the cases run: a process pool on this machine, or Ray tasks (local or a cluster).

Both take a picklable function and an iterator of tasks and yield ``(task, result)`` as the
tasks finish (in any order), with at most a few tasks in flight (the iterator is read as
slots free up: memory does not grow with the number of cases). A task whose worker died
gets a ``Lost`` result instead, after one retry:

* ``ProcessBackend``: ``concurrent.futures.ProcessPoolExecutor``, one case per task. A worker
  that dies breaks the whole pool (``BrokenProcessPool`` for every task in it): the tasks
  that were in it are the suspects, and each is retried once *alone* in a new pool, so the
  case that kills its worker is told apart from those that shared the pool with it; one that
  kills its worker again is ``Lost``. Workers are started by a forkserver that has imported
  the worker module (fast starts, and no fork of a process with running threads). They
  ignore SIGINT: on Ctrl-C the parent drops the queued cases and gives the running ones'
  results when they end.
* ``RayBackend``: ``ray.remote`` tasks with ``max_retries=1`` (Ray retries a task whose
  worker died once; a second death is ``Lost``), on ``ray.init()`` (``num_cpus`` = jobs) or an
  existing cluster (``address``; this package's code is shipped to it with the task's
  ``runtime_env``: the cluster's Python needs only the dependencies). Ray is optional:
  ``pip install mm_arm[ray]``.
* ``InlineBackend``: in this process, one task after the other (tests, debugging).

No scheduler, queue or RPC of our own: the pool's and Ray's.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Protocol

from mm_control.sweeps.axes import SweepError

BACKENDS = ("process", "ray")
RAY_HINT = "the ray backend needs Ray: pip install 'mm_arm[ray]' (or: pip install ray)"
_END = object()


@dataclass(frozen=True)
class Lost:
    """No result: the task's worker died (after the retry)."""

    message: str


Outcome = tuple[Any, Any]  # (task, its result or Lost)


class Backend(Protocol):
    """What the engine runs cases on."""

    name: str
    workers: int

    def run(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Outcome]: ...


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # (not Linux)
        return os.cpu_count() or 1


class InlineBackend:
    name = "inline"
    workers = 1

    def run(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Outcome]:
        for task in tasks:
            yield task, fn(task)


class ProcessBackend:
    """A process pool of ``jobs`` workers (see the module docstring)."""

    name = "process"

    def __init__(self, jobs: int | None = None, preload: tuple[str, ...] = ()) -> None:
        self.workers = jobs or default_jobs()
        if self.workers < 1:
            raise SweepError(f"-j {jobs}: at least one worker")
        methods = multiprocessing.get_all_start_methods()
        self._context = multiprocessing.get_context(
            "forkserver" if "forkserver" in methods else "spawn"
        )
        if preload and self._context.get_start_method() == "forkserver":
            self._context.set_forkserver_preload(list(preload))

    def executor(self) -> ProcessPoolExecutor:
        """A pool of this backend's workers kept for many short rounds of tasks (the caller
        shuts it down): identification's Jacobians, where a pool per round would pay its start
        every round."""
        return self._pool()

    def _pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            self.workers, mp_context=self._context, initializer=_ignore_sigint
        )

    def run(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Outcome]:
        source = iter(tasks)
        suspects: deque[Any] = deque()  # tasks of a broken pool, to retry alone
        inflight: dict[Future, tuple[Any, bool]] = {}  # future -> (task, ran alone)
        pool = self._pool()
        exhausted = False
        try:
            while True:
                # fill the free slots; a suspect runs alone (it may be the one that kills)
                while True:
                    if suspects:
                        if not inflight:
                            task = suspects.popleft()
                            inflight[pool.submit(fn, task)] = (task, True)
                        break
                    if exhausted or len(inflight) >= self.workers:
                        break
                    task = next(source, _END)
                    if task is _END:
                        exhausted = True
                        break
                    inflight[pool.submit(fn, task)] = (task, False)
                if not inflight:
                    return
                try:
                    done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                except KeyboardInterrupt:
                    yield from self._finish_running(inflight)
                    raise
                broken = any(isinstance(f.exception(), BrokenProcessPool) for f in done)
                if broken:  # every task in the pool failed with it (or is about to)
                    wait(inflight)
                    done = set(inflight)
                for future in done:
                    task, alone = inflight.pop(future)
                    err = future.exception()
                    if isinstance(err, BrokenProcessPool):
                        if alone:
                            yield task, Lost(f"its worker died twice ({err})")
                        else:
                            suspects.append(task)
                    elif err is not None:
                        yield task, Lost(f"{type(err).__name__}: {err}")
                    else:
                        yield task, future.result()
                if broken:
                    pool.shutdown(wait=True, cancel_futures=True)
                    pool = self._pool()
        finally:
            # (an early stop: queued cases are dropped, running ones end)
            pool.shutdown(wait=True, cancel_futures=True)

    @staticmethod
    def _finish_running(inflight: dict[Future, tuple[Any, bool]]) -> Iterator[Outcome]:
        """Ctrl-C: drop the queued tasks, let the running ones end (the workers ignore SIGINT:
        a case is never cut in half; each takes seconds) and give their results."""
        for future in inflight:
            future.cancel()
        running = [f for f in inflight if not f.cancelled()]
        if running:
            print(f"\nstopping: {len(running)} running case(s) to finish", file=sys.stderr)
        for future in as_completed(running):
            if future.exception() is None:
                yield inflight[future][0], future.result()


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the parent, which stops the sweep (a terminal sends
    SIGINT to the whole process group; a worker interrupted mid-case would be a lost case,
    or a worker interrupted while idle a broken pool)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class RayBackend:
    """Ray tasks on a local instance or a cluster (see the module docstring)."""

    name = "ray"

    def __init__(self, jobs: int | None = None, address: str | None = None) -> None:
        try:
            import ray  # noqa: F401
        except ImportError:
            raise SweepError(RAY_HINT) from None
        self.jobs, self.address = jobs, address
        self.workers = jobs or 0  # known once connected

    def _connect(self) -> bool:
        """ray.init unless already connected; True if this call started it."""
        import ray

        if ray.is_initialized():
            return False
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if self.address:
            import mm_control
            import mm_msgs_py
            import mm_sim

            kwargs["address"] = self.address
            kwargs["runtime_env"] = {"py_modules": [mm_msgs_py, mm_sim, mm_control]}
        elif self.jobs:
            kwargs["num_cpus"] = self.jobs
        ray.init(**kwargs)
        return True

    def run(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Outcome]:
        import ray
        from ray.exceptions import RayError, WorkerCrashedError

        started = self._connect()
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = self.jobs or cpus
        # two per worker in flight: the next task is waiting when one finishes
        window = 2 * self.workers
        remote = ray.remote(num_cpus=1, max_retries=1)(fn)
        source = iter(tasks)
        inflight: dict[Any, Any] = {}
        exhausted = False
        try:
            while True:
                while not exhausted and len(inflight) < window:
                    task = next(source, _END)
                    if task is _END:
                        exhausted = True
                    else:
                        inflight[remote.remote(task)] = task
                if not inflight:
                    return
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    task = inflight.pop(ref)
                    try:
                        yield task, ray.get(ref)
                    except WorkerCrashedError as err:
                        yield task, Lost(f"its worker died twice (Ray: {err})")
                    except RayError as err:
                        if isinstance(getattr(err, "cause", None), KeyboardInterrupt):
                            raise KeyboardInterrupt from None
                        yield task, Lost(f"{type(err).__name__}: {err}")
        finally:
            for ref in inflight:
                ray.cancel(ref, force=True)
            if started:
                ray.shutdown()


def make_backend(name: str, jobs: int | None = None, address: str | None = None) -> Backend:
    """The backend called ``name`` (``SweepError`` if it cannot be had)."""
    if name == "process":
        if address:
            raise SweepError("--address is for the ray backend")
        return ProcessBackend(jobs, preload=("mm_control.sweeps.worker",))
    if name == "ray":
        return RayBackend(jobs, address)
    if name == "inline":
        return InlineBackend()
    raise SweepError(f"backend {name!r} is not one of {BACKENDS}")


__all__ = [
    "BACKENDS",
    "RAY_HINT",
    "Backend",
    "InlineBackend",
    "Lost",
    "ProcessBackend",
    "RayBackend",
    "default_jobs",
    "make_backend",
]
