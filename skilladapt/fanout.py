"""Fan-out: run one function over independent items as Ray tasks, results streamed back to the driver.

The one engine for parallel work in the project (issue 19; how to use it: docs/ray.md). Trials of a
benchmark and per-object model trainings are independent items: :func:`run` submits ``fn(item)`` as Ray
tasks, each declaring its resources (``threads_per_task`` CPUs, optionally ``memory_mb``), and sets the
torch / OpenMP threads inside the task from them, so two tasks never fight over one core. Results come
back to the *driver* in completion order: ``on_result`` runs there (the only writer of a result
cache), a bounded number of tasks is in flight (an interrupt loses little), and one tqdm bar on the
driver counts them.

``address=None`` starts a local Ray instance sized to the machine (``num_cpus = workers or
os.cpu_count()``; no dashboard, workers' output not forwarded) and shuts it down afterwards; an
already initialised Ray (a test's cluster, a caller's ``ray.init``) is reused and left running.
``address="ray://host:10001"`` / ``"host:6379"`` / ``"auto"`` connects to an existing cluster. With
``workers <= 1``, or without Ray installed and no address, the items run in-process, one after the
other, under the same thread settings: the results are the same either way.

Ray is imported lazily (the ``[ray]`` extra); this module imports nothing of the simulator.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable, Sequence
from typing import Any, TypeVar

from skilladapt.errors import InvalidInputError, SkillAdaptError

T = TypeVar("T")
R = TypeVar("R")

#: environment variables forwarded from the driver to the workers of a cluster (``runtime_env``; a
#: local instance's workers inherit the driver's environment) and, where a task finds them unset, to it
FORWARDED_ENV = ("MUJOCO_GL", "PYTHONHASHSEED", "SKILLADAPT_ROBOSUITE_ASSETS", "SKILLADAPT_TORCH_THREADS")
#: tasks in flight per concurrent slot: enough to keep every worker busy, few enough that an
#: interrupted run loses little
IN_FLIGHT_PER_SLOT = 2
#: the object store of a local instance, bytes (results are small records; Ray's default is 30 % of RAM)
LOCAL_OBJECT_STORE_BYTES = 128 * 1024**2
#: seconds the tasks of a failed or interrupted run get to stop after a graceful cancel (an interrupt
#: raised inside them) before their workers are killed
CANCEL_GRACE_S = 5.0


class FanoutError(SkillAdaptError, RuntimeError):
    """A task failed on a worker (an exception in ``fn``, or the worker died): names the item; the
    worker's exception and traceback are in the message and in ``cause``."""

    def __init__(self, item: Any, message: str, cause: BaseException | None = None) -> None:
        super().__init__(message)
        self.item = item
        self.cause = cause


def ray_available() -> bool:
    """Whether Ray can be imported (the ``[ray]`` extra is installed)."""
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def set_threads(threads: int) -> int:
    """Set this process's torch intra-op threads and ``OMP_NUM_THREADS`` to ``threads``; returns the
    previous torch thread count (to restore in-process)."""
    threads = max(1, int(threads))
    os.environ["OMP_NUM_THREADS"] = str(threads)
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a core dependency
        return threads
    previous = int(torch.get_num_threads())
    torch.set_num_threads(threads)
    return previous


def _call(fn: Callable[[Any], Any], item: Any, threads: int, env: dict[str, str]) -> Any:
    """The body of one task on a worker: the driver's environment, the declared threads, then ``fn``."""
    for k, v in env.items():
        os.environ.setdefault(k, v)
    set_threads(threads)
    return fn(item)


def _driver_env() -> dict[str, str]:
    return {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}


def _local_pythonpath() -> str:
    """The driver's ``sys.path`` folders, for the workers of a local instance (the editable install
    resolves the package itself; this carries what a caller added, such as test helper folders)."""
    prefixes = tuple({sys.prefix, sys.base_prefix, sys.exec_prefix})  # the interpreter's own folders
    entries = [p for p in sys.path if p and os.path.isdir(p) and not p.startswith(prefixes)]
    old = os.environ.get("PYTHONPATH", "")
    return os.pathsep.join(dict.fromkeys([*entries, *([old] if old else [])]))


def _start_ray(address: str | None, workers: int | None) -> bool:
    """Initialise Ray unless it already is; returns whether this call started it (and must shut it down)."""
    import ray

    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report from a benchmark run
    env = _driver_env()
    kw: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,  # per-task output stays in the worker logs; the driver shows the bar
        "configure_logging": True,
        "logging_level": "WARNING",
    }
    if address is None:
        # the local instance's processes inherit the driver's environment as ray.init starts them: a
        # runtime_env would make Ray start another set of workers for it (seconds, measured ~2.5 s)
        kw.update(num_cpus=int(workers or os.cpu_count() or 1), object_store_memory=LOCAL_OBJECT_STORE_BYTES)
        old = os.environ.get("PYTHONPATH")
        os.environ["PYTHONPATH"] = _local_pythonpath()
        try:
            ray.init(**kw)
        finally:
            if old is None:
                os.environ.pop("PYTHONPATH", None)
            else:
                os.environ["PYTHONPATH"] = old
    else:
        ray.init(address=address, runtime_env={"env_vars": env}, **kw)
    return True


def _slots(workers: int | None, threads: int) -> int:
    """How many tasks can run at once: the CPUs (``workers`` or the cluster's) over each task's threads."""
    import ray

    cpus = workers if workers else int(ray.cluster_resources().get("CPU", 1))
    return max(1, cpus // max(1, threads))


def run(
    fn: Callable[[T], R],
    items: Iterable[T],
    *,
    address: str | None = None,
    workers: int | None = None,
    threads_per_task: int = 1,
    memory_mb: int | None = None,
    progress: bool = True,
    desc: str = "tasks",
    on_result: Callable[[T, R], None] | None = None,
    done_before: int = 0,
) -> list[R]:
    """``[fn(item) for item in items]``, as Ray tasks; the results in item order.

    ``fn`` must be picklable (a module-level function or a :func:`functools.partial` of one; Ray
    pickles it with cloudpickle) and so must the items and results. Each task declares
    ``threads_per_task`` CPUs and, when given, ``memory_mb`` of memory, and runs with that many torch
    / OpenMP threads. ``on_result(item, result)`` runs on the driver as each task finishes
    (completion order). ``workers``: the CPUs of a local instance, or at most this many CPUs' worth of
    tasks at once on a cluster (default: all of them); ``workers <= 1`` runs in-process.
    ``done_before``: items already done elsewhere (a cache), counted on the bar as finished.
    A failed task raises :class:`FanoutError` naming its item, after the tasks still running are
    cancelled; the results already handed to ``on_result`` stay handed.
    """
    if threads_per_task < 1 or (memory_mb is not None and memory_mb <= 0):
        raise InvalidInputError(f"threads_per_task must be >= 1 and memory_mb > 0; got {threads_per_task}, {memory_mb}")
    todo: Sequence[T] = list(items)
    threads = int(threads_per_task)
    from tqdm.auto import tqdm

    bar = tqdm(
        total=len(todo) + done_before,
        initial=done_before,
        desc=desc,
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    try:
        if not todo:
            return []
        in_process = (workers is not None and workers <= 1) or (address is None and not ray_available())
        if in_process:
            if workers is None or workers > 1:
                bar.write(f"[fanout] Ray is not installed (the [ray] extra): {desc} run in-process", file=sys.stderr)
            return _run_in_process(fn, todo, threads, on_result, bar)
        if not ray_available():
            raise InvalidInputError(f"--ray-address {address!r} needs Ray: pip install 'skilladapt[ray]'")
        return _run_ray(fn, todo, address, workers, threads, memory_mb, on_result, bar)
    finally:
        bar.close()


def _run_in_process(
    fn: Callable[[T], R], todo: Sequence[T], threads: int, on_result: Callable[[T, R], None] | None, bar: Any
) -> list[R]:
    previous = set_threads(threads)  # as in a task: the same results either way
    out: list[R] = []
    try:
        for item in todo:
            try:
                r = fn(item)
            except Exception as exc:
                raise FanoutError(item, f"{item!r} failed: {type(exc).__name__}: {exc}", exc) from exc
            if on_result is not None:
                on_result(item, r)
            out.append(r)
            bar.update(1)
    finally:
        set_threads(previous)
    return out


def _run_ray(
    fn: Callable[[T], R],
    todo: Sequence[T],
    address: str | None,
    workers: int | None,
    threads: int,
    memory_mb: int | None,
    on_result: Callable[[T, R], None] | None,
    bar: Any,
) -> list[R]:
    import ray

    started = _start_ray(address, workers)
    try:
        cpus = float(ray.cluster_resources().get("CPU", 0))
        if threads > cpus:  # Ray would wait for a node that large for ever
            raise InvalidInputError(f"a task of {threads} CPUs (threads_per_task) cannot run on a cluster of {cpus:g}")
        options: dict[str, Any] = {"num_cpus": threads, "max_retries": 0}
        if memory_mb is not None:
            options["memory"] = int(memory_mb) * 1024**2
        task = ray.remote(_call).options(**options)
        fn_ref = ray.put(fn)  # pickled once, not once per task
        env = _driver_env()
        limit = IN_FLIGHT_PER_SLOT * _slots(workers, threads)
        results: dict[int, R] = {}
        in_flight: dict[Any, int] = {}
        nxt = 0
        try:
            while nxt < len(todo) or in_flight:
                while nxt < len(todo) and len(in_flight) < limit:
                    in_flight[task.remote(fn_ref, todo[nxt], threads, env)] = nxt
                    nxt += 1
                ready, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in ready:
                    i = in_flight.pop(ref)
                    try:
                        r = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        raise _task_error(todo[i], exc) from exc
                    if on_result is not None:
                        on_result(todo[i], r)
                    results[i] = r
                    bar.update(1)
        finally:
            if in_flight:  # an error or an interrupt: the rest is not wanted
                _drain(list(in_flight))
        return [results[i] for i in range(len(todo))]
    finally:
        if started:
            ray.shutdown()


def _drain(refs: list[Any]) -> None:
    """Cancel ``refs`` and wait until every one has ended, so that no task of a run outlives it.

    A graceful cancel first (a queued task never starts, a running one gets an interrupt); a task still
    running after :data:`CANCEL_GRACE_S` has its worker killed, and that kill is waited for too. A
    force-cancel alone returns before the worker is dead: the next run's tasks could then be handed to
    a dying worker and fail with it (the flaky resume test of issue 19's sweep).
    """
    import ray

    for ref in refs:
        ray.cancel(ref)
    _, pending = ray.wait(refs, num_returns=len(refs), timeout=CANCEL_GRACE_S, fetch_local=False)
    for ref in pending:
        ray.cancel(ref, force=True)
    if pending:
        ray.wait(pending, num_returns=len(pending), timeout=CANCEL_GRACE_S, fetch_local=False)


def _task_error(item: Any, exc: BaseException) -> FanoutError:
    import re

    cause = getattr(exc, "cause", None)
    what = f"{type(cause).__name__}: {cause}" if isinstance(cause, BaseException) else type(exc).__name__
    trace = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))  # Ray colours the task name
    return FanoutError(item, f"{item!r} failed on a Ray worker: {what}\n{trace}", cause or exc)
