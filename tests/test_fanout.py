"""skilladapt.fanout on a local Ray cluster of 2 worker processes (docs/ray.md): a tiny two-object
"training" (a stand-in that records its threads and writes an artefact into a shared root), threads
from the declared resources, results in item order, a worker's error named by its item."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="ray is not installed (the [ray] extra)")

from skilladapt import fanout  # noqa: E402
from skilladapt.errors import InvalidInputError  # noqa: E402

# the workers cannot import this test module by name (pytest imports it by path): pickle its functions by value
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


def stand_in_training(job: tuple[str, str]) -> dict[str, object]:
    """Not a training: what a task sees (its threads, its process) and an artefact in the shared root."""
    import torch

    obj, root = job
    t0 = time.time()
    time.sleep(0.3)
    folder = Path(root) / obj
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "model.txt").write_text(f"{obj} by {os.getpid()}")
    return {
        "object": obj,
        "threads": torch.get_num_threads(),
        "omp": os.environ.get("OMP_NUM_THREADS"),
        "pid": os.getpid(),
        "start": t0,
        "end": time.time(),
    }


def fails_on_two(x: int) -> int:
    if x == 2:
        raise ValueError("two is not allowed")
    return x * 10


def test_two_object_training_lands_in_shared_root(ray_cluster, tmp_path):
    seen = []
    jobs = [("hammer", str(tmp_path)), ("wrench", str(tmp_path))]
    out = fanout.run(
        stand_in_training,
        jobs,
        workers=2,
        threads_per_task=1,
        progress=False,
        on_result=lambda job, r: seen.append((job[0], os.getpid())),
    )
    assert [r["object"] for r in out] == ["hammer", "wrench"]  # item order, whatever finished first
    assert all(r["threads"] == 1 and r["omp"] == "1" for r in out)
    assert all(r["pid"] != os.getpid() for r in out)  # ran in worker processes
    assert sorted(o for o, _ in seen) == ["hammer", "wrench"]
    assert {pid for _, pid in seen} == {os.getpid()}  # on_result runs on the driver
    for obj in ("hammer", "wrench"):
        assert (tmp_path / obj / "model.txt").read_text().startswith(obj)
    assert ray.is_initialized()  # a Ray it did not start is left running


def test_threads_follow_declared_cpus(ray_cluster, tmp_path):
    """Two 2-thread tasks on 2 CPUs: each runs with 2 threads, and never both at once."""
    out = fanout.run(
        stand_in_training,
        [("hammer", str(tmp_path)), ("wrench", str(tmp_path))],
        workers=2,
        threads_per_task=2,
        progress=False,
    )
    assert [r["threads"] for r in out] == [2, 2]
    a, b = sorted(out, key=lambda r: r["start"])
    assert b["start"] >= a["end"]


def test_worker_error_names_the_item(ray_cluster):
    with pytest.raises(fanout.FanoutError, match="two is not allowed") as info:
        fanout.run(fails_on_two, [1, 2, 3], workers=2, progress=False)
    assert info.value.item == 2
    assert isinstance(info.value.cause, ValueError)
    assert "\x1b[" not in str(info.value)


def test_in_process_gives_the_same_results(ray_cluster):
    items = list(range(7))
    on_ray = fanout.run(fails_on_two, [i for i in items if i != 2], workers=2, progress=False)
    in_process = fanout.run(fails_on_two, [i for i in items if i != 2], workers=1, progress=False)
    assert on_ray == in_process == [10 * i for i in items if i != 2]
    with pytest.raises(fanout.FanoutError) as info:
        fanout.run(fails_on_two, [1, 2], workers=1, progress=False)
    assert info.value.item == 2


def test_a_task_larger_than_the_cluster_is_refused(ray_cluster):
    with pytest.raises(InvalidInputError, match="cannot run"):
        fanout.run(abs, [1], workers=2, threads_per_task=3, progress=False)


def test_arguments_are_checked():
    with pytest.raises(InvalidInputError):
        fanout.run(abs, [1], threads_per_task=0)
    with pytest.raises(InvalidInputError):
        fanout.run(abs, [1], memory_mb=0)
    assert fanout.run(abs, [], workers=2) == []


def test_without_ray_runs_in_process(monkeypatch, capsys):
    monkeypatch.setattr(fanout, "ray_available", lambda: False)
    assert fanout.run(fails_on_two, [1, 3], workers=2, progress=False) == [10, 30]
    assert "run in-process" in capsys.readouterr().err
    with pytest.raises(InvalidInputError, match="needs Ray"):
        fanout.run(fails_on_two, [1], address="auto", progress=False)
