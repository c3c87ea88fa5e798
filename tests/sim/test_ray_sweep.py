"""The experiments on Ray (runner.run_trials through skilladapt.fanout, docs/ray.md): a tiny sweep on a
local cluster of 2 worker processes gives the records of the in-process path, resumes after an
interruption and re-renders without running; the per-object training fan-out (skilladapt.sim.training)
trains the shared EEF steps first."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="ray is not installed (the [ray] extra)")

from skilladapt import fanout  # noqa: E402
from skilladapt.sim import training  # noqa: E402
from skilladapt.sim.experiments.runner import ResultStore, TrialSpec, run_trials  # noqa: E402

# the workers cannot import this test module by name (pytest imports it by path): pickle its functions by value
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


def cheap_trial(spec: TrialSpec) -> dict[str, Any]:
    """A trial without a simulator: draws from the trial's own seed and does a little torch arithmetic
    (its thread count must not change the record)."""
    import torch

    rng = np.random.default_rng(spec.rng_seed("cheap"))
    x = torch.from_numpy(rng.normal(size=(64, 64)))
    if spec.options.get("fail_at") == spec.index:
        raise RuntimeError(f"interrupted at {spec.index}")
    return {
        "value": float((x @ x.T).sum()),
        "draw": rng.normal(size=3),
        "align_wall_s": float(rng.random()),  # stands for a timing field
        "marker": spec.options.get("marker", "first"),
    }


def same(records: list[dict[str, Any]], **override: Any) -> list[dict[str, Any]]:
    """The records without ``code``: each process fingerprints the sources it reads, and a working tree
    edited while the test runs gives two fingerprints (not what these tests are about)."""
    return [{k: v for k, v in {**r, **override}.items() if k != "code"} for r in records]


def specs(n: int = 10, **options: Any) -> list[TrialSpec]:
    return [
        TrialSpec("accuracy", "emulated", "hammer", m, m, 0, (k % 2, k // 2), options)
        for m in ("none", "oracle")
        for k in range(n // 2)
    ]


def test_sweep_matches_the_in_process_path(ray_cluster, tmp_path):
    run_trials(specs(), cheap_trial, ResultStore(tmp_path / "a.jsonl"), workers=1, progress=False)
    got = run_trials(specs(), cheap_trial, ResultStore(tmp_path / "b.jsonl"), workers=2)
    assert [r["key"] for r in got] == [s.key for s in specs()]
    a, b = (ResultStore(tmp_path / f"{x}.jsonl").get(specs()) for x in "ab")
    assert len(b) == len(specs())
    assert same(a) == same(b)  # bit-identical as written, timing field included: nothing here depends on the clock


def test_interrupted_sweep_resumes(ray_cluster, tmp_path):
    path = tmp_path / "trials.jsonl"
    with pytest.raises(fanout.FanoutError, match="interrupted") as info:
        run_trials(specs(fail_at=(0, 2)), cheap_trial, ResultStore(path), workers=2, progress=False)
    assert isinstance(info.value.item, TrialSpec) and info.value.item.index == (0, 2)
    first = ResultStore(path)
    assert 0 < len(first) < len(specs())  # what finished before the failure is kept
    got = run_trials(specs(marker="second"), cheap_trial, ResultStore(path), workers=2, progress=False)
    markers = {r["key"]: r["marker"] for r in got}
    assert all(markers[k] == "first" for k in first.records)  # not rerun
    assert sum(m == "second" for m in markers.values()) == len(specs()) - len(first)
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    assert len(lines) == len(specs())  # each trial ran once
    # finished: re-renders without running anything (a failing trial would raise)
    again = run_trials(specs(fail_at=(0, 0)), cheap_trial, ResultStore(path), workers=2, progress=False)
    assert [r["key"] for r in again] == [s.key for s in specs()]
    run_trials(specs(), cheap_trial, ResultStore(tmp_path / "ref.jsonl"), workers=1, progress=False)
    ref = ResultStore(tmp_path / "ref.jsonl").get(specs())
    resumed = ResultStore(path).get(specs())
    assert same(resumed, marker=0) == same(ref, marker=0)


def slow_unless_first(i: int) -> int:
    """Item 0 fails at once; the others would take 30 s (in short sleeps, so an interrupt reaches them)."""
    import time

    if i == 0:
        time.sleep(0.3)
        raise RuntimeError("the first item fails")
    for _ in range(300):
        time.sleep(0.1)
    return i


def test_a_failed_run_leaves_no_task_running(ray_cluster, monkeypatch):
    """When run() raises, every task it had in flight has ended (cancelled, not left to run or to die
    later under the next run's tasks), and ending them took the grace, not the tasks' 30 s."""
    import time

    cancelled: list[Any] = []
    real_cancel = ray.cancel

    def spy(ref: Any, **kw: Any) -> None:
        cancelled.append(ref)
        real_cancel(ref, **kw)

    monkeypatch.setattr(ray, "cancel", spy)
    t0 = time.monotonic()
    with pytest.raises(fanout.FanoutError, match="the first item fails"):
        fanout.run(slow_unless_first, range(4), workers=2, progress=False)
    assert time.monotonic() - t0 < 25
    assert cancelled  # items 1-3 were in flight
    refs = list(dict.fromkeys(cancelled))  # a task still running after the grace is cancelled twice
    _, pending = ray.wait(refs, num_returns=len(refs), timeout=0)
    assert not pending
    monkeypatch.setattr(ray, "cancel", real_cancel)
    assert fanout.run(cheap_square, range(6), workers=2, progress=False) == [i * i for i in range(6)]


def cheap_square(i: int) -> int:
    return i * i


def test_train_objects_trains_the_shared_steps_first(monkeypatch, tmp_path):
    """In-process (workers=1): with the EEF steps not cached, one object per modality goes first."""
    calls: list[tuple[str, str]] = []

    def fake_train(job: tuple[str, str, str, str, Any]) -> dict[str, Any]:
        obj, mod, _preset, root, _scene = job
        calls.append((obj, mod))
        return {"object": obj, "modality": mod, "models": str(Path(root) / obj), "seconds": 0.0, "threads": 2}

    monkeypatch.setattr(training, "_train_one", fake_train)
    monkeypatch.setattr(training, "_eef_ready", lambda mod, *_: mod == "depth")
    out = training.train_objects(
        ["hammer", "wrench"], ["rgb", "depth"], "tiny", workers=1, models_root=tmp_path, progress=False
    )
    assert calls[0] == ("hammer", "rgb")  # the rgb EEF steps are made by the first rgb training alone
    assert sorted(calls[1:]) == [("hammer", "depth"), ("wrench", "depth"), ("wrench", "rgb")]
    assert out[("wrench", "rgb")] == tmp_path.resolve() / "wrench"
