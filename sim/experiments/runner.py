"""Running trials: an append-only JSONL cache keyed per trial, and Ray tasks (:mod:`skilladapt.fanout`)
with one progress bar on the driver.

A trial is a :class:`TrialSpec` (picklable: names, seeds and indices, never a MuJoCo object). Each
worker process builds its own worlds (MuJoCo models and GL contexts do not pickle) and keeps the
last few in a small cache, so consecutive trials on one object reuse a world. Results are appended
to ``trials.jsonl`` by the driver only, one line per finished trial, flushed and fsynced: an
interrupted run resumes where it stopped, a finished one re-renders its tables without simulating.
A torn last line (the process was killed mid-write) is ignored on load.
"""

from __future__ import annotations

import functools
import json
import os
import re
import zlib
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skilladapt.io import to_jsonable

#: bump when a change to the trial procedure makes old cached results incomparable
PROCEDURE_VERSION = 4  # 4: the honest rig (deployment lighting per trial, sensor and arm realism); 3: redrawn grasps
#: the sources whose change can change a trial's outcome (fingerprinted into every record)
_FINGERPRINTED = (
    "sim/*.py",
    "sim/tasks/*.py",
    "sim/experiments/*.py",
    "skilladapt/**/*.py",
)
#: command-line front ends: they parse arguments, prepare models and render tables, and a trial's
#: outcome is fixed by its spec (its key) and the trial functions, so editing them leaves the cache valid
_NOT_FINGERPRINTED = frozenset(
    {
        "sim/cli.py",
        "sim/rig.py",
        "sim/accuracy.py",
        "sim/experiments/cli.py",
        "sim/experiments/__main__.py",
        "sim/experiments/report.py",
        "skilladapt/cli.py",
        "skilladapt/commands/__init__.py",
        "skilladapt/commands/learn.py",
        "skilladapt/commands/models.py",
        "skilladapt/commands/rig.py",
    }
)
_CODE: str | None = None


def code_fingerprint() -> str:
    """A short hash of the simulator, method and experiment sources this trial ran with. Records of one
    key from different code are not comparable: the summary says when a cache mixes fingerprints."""
    global _CODE
    if _CODE is None:
        import hashlib

        root = Path(__file__).resolve().parents[2]
        h = hashlib.sha256()
        for pattern in _FINGERPRINTED:
            for f in sorted(root.glob(pattern)):
                if f.relative_to(root).as_posix() in _NOT_FINGERPRINTED:
                    continue
                h.update(f.relative_to(root).as_posix().encode())
                h.update(f.read_bytes())
        _CODE = h.hexdigest()[:12]
    return _CODE


#: the part of a method label that names the deployment scene (``--deploy-scene``)
_DEPLOY_TAG = re.compile(r"@deploy-[0-9a-f]+")


@dataclass(frozen=True)
class TrialSpec:
    """One trial. ``key`` identifies it in the cache: experiment / protocol / subject / method label / seed / index."""

    experiment: str  # "accuracy", "peg" or "tasks"
    protocol: str  # accuracy: "emulated" | "regrasp"; peg/tasks: "replay"
    subject: str  # object (accuracy) or task name (peg, tasks)
    method: str
    label: str  # method label (carries the mask source of the baselines, the preset of learned methods)
    seed: int
    index: tuple[int, ...]  # accuracy: (skill grasp i, deployment j); peg/tasks: (trial k,)
    options: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    @property
    def key(self) -> str:
        idx = ".".join(str(i) for i in self.index)
        return f"v{PROCEDURE_VERSION}/{self.experiment}/{self.protocol}/{self.subject}/{self.label}/s{self.seed}/{idx}"

    def base_seed(self, *parts: object) -> list[int]:
        """A seed for ``np.random.default_rng`` from the run seed, the experiment, the subject and
        ``parts``: stable across processes and runs (no ``hash()``) and independent of the method and
        the protocol, so every method sees the same grasps and fixture poses."""
        words = [int(self.seed), zlib.crc32(self.experiment.encode()), zlib.crc32(self.subject.encode())]
        for p in parts:
            words.append(int(p) if isinstance(p, int | np.integer) else zlib.crc32(str(p).encode()))
        return words

    def lighting_seed(self) -> int:
        """The trial's deployment lighting draw (:func:`skilladapt.sim.scene.deployment_scene`): one per
        trial index, the same for every method and protocol, so all of them see the same light."""
        return int(np.random.SeedSequence(self.base_seed("lighting", *self.index)).generate_state(1)[0])

    def rng_seed(self, *parts: object) -> list[int]:
        """:meth:`base_seed` of this trial's index, the protocol, the method and ``parts`` (sensor noise,
        RANSAC): different for every trial. A run deployed in another scene (``--deploy-scene``, the
        label's ``@deploy-`` part) draws the same as the run it varies, so that what differs between
        them is the scene's doing, not another noise draw's."""
        return self.base_seed(*self.index, self.protocol, _DEPLOY_TAG.sub("", self.label), *parts)


# --------------------------------------------------------------------------------------------
# the cache
# --------------------------------------------------------------------------------------------


class ResultStore:
    """Append-only JSONL of trial records (each has ``key``); the latest record of a key wins."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.records: dict[str, dict[str, Any]] = {}
        if self.path.exists():
            with self.path.open("r", encoding="utf-8") as fh:
                for line in fh:
                    line = line.strip()
                    if not line:
                        continue
                    try:
                        rec = json.loads(line)
                    except json.JSONDecodeError:
                        continue  # a torn line from an interrupted write
                    if isinstance(rec, dict) and "key" in rec:
                        self.records[rec["key"]] = rec

    def __contains__(self, key: str) -> bool:
        return key in self.records

    def __len__(self) -> int:
        return len(self.records)

    def is_stale(self, key: str) -> bool:
        """Whether the record of ``key`` was made by code other than the current :func:`code_fingerprint`."""
        return self.records[key].get("code") != code_fingerprint()

    def pending(self, specs: Sequence[TrialSpec], *, rerun_stale: bool = False) -> list[TrialSpec]:
        """The distinct ``specs`` to run: those without a record, and with ``rerun_stale`` those whose
        record another version of the code made."""
        return [s for s in dict.fromkeys(specs) if s.key not in self or (rerun_stale and self.is_stale(s.key))]

    def append(self, rec: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps(to_jsonable(rec, nonfinite_as_null=True), sort_keys=True)
        with self.path.open("a", encoding="utf-8") as fh:
            # a torn last line (killed mid-write) must not swallow this record
            if fh.tell() > 0 and not self._ends_with_newline():
                fh.write("\n")
            fh.write(line + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        self.records[rec["key"]] = rec

    def _ends_with_newline(self) -> bool:
        with self.path.open("rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) == b"\n"

    def get(self, specs: Iterable[TrialSpec]) -> list[dict[str, Any]]:
        return [self.records[s.key] for s in specs if s.key in self.records]


# --------------------------------------------------------------------------------------------
# per-worker state
# --------------------------------------------------------------------------------------------


class WorkerCache:
    """The worlds of one process (LRU, ``maxsize`` of them) and the method context."""

    def __init__(self, maxsize: int = 2) -> None:
        self.maxsize = maxsize
        self.worlds: OrderedDict[Any, Any] = OrderedDict()
        self.contexts: dict[Any, Any] = {}

    def world(self, key: Any, build: Callable[[], Any]) -> Any:
        if key in self.worlds:
            self.worlds.move_to_end(key)
            return self.worlds[key]
        while len(self.worlds) >= self.maxsize:
            _, old = self.worlds.popitem(last=False)
            close = getattr(old, "close", None)
            if callable(close):
                close()
        w = build()
        self.worlds[key] = w
        return w


_CACHE: WorkerCache | None = None


def worker_cache() -> WorkerCache:
    global _CACHE
    if _CACHE is None:
        _CACHE = WorkerCache()
    return _CACHE


#: torch intra-op threads of a trial, in a worker process or in-process alike: a thread count
#: changes the order of floating-point reductions, and so the records
TRIAL_THREADS = 1


def _execute(fn: Callable[[TrialSpec], dict[str, Any]], spec: TrialSpec) -> dict[str, Any]:
    rec = fn(spec)
    rec.update(
        code=code_fingerprint(),
        key=spec.key,
        experiment=spec.experiment,
        protocol=spec.protocol,
        subject=spec.subject,
        method=spec.method,
        label=spec.label,
        seed=spec.seed,
        index=list(spec.index),
    )
    return rec


def _run_trial(fn: Callable[[TrialSpec], dict[str, Any]], spec: TrialSpec) -> dict[str, Any]:
    """One trial where the engine runs it (a Ray worker, or in-process), stamped by :func:`_execute`."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    return _execute(fn, spec)


#: the memory a trial declares to Ray, MiB (a world, its renderer and one object's models: ~0.5-1 GiB
#: resident per worker, measured); ``None`` lets Ray pack trials by CPU alone
TRIAL_MEMORY_MB: int | None = None


def run_trials(
    specs: Sequence[TrialSpec],
    fn: Callable[[TrialSpec], dict[str, Any]],
    store: ResultStore,
    *,
    workers: int | None = 2,
    progress: bool = True,
    desc: str = "trials",
    rerun_stale: bool = False,
    address: str | None = None,
) -> list[dict[str, Any]]:
    """Run the specs not yet in ``store`` (``fn`` must be a module-level function) as tasks of
    :func:`skilladapt.fanout.run` (Ray: a local instance of ``workers`` CPUs, or the cluster at
    ``address``; ``workers <= 1``: in-process), append each result on the driver as it finishes, and
    return the records of all ``specs`` in order. Every trial runs with :data:`TRIAL_THREADS` torch
    threads wherever it runs, so the records do not depend on the engine or the worker count.
    ``rerun_stale``: also rerun the cached trials whose record was made by other code (its ``code`` is
    not :func:`code_fingerprint`)."""
    from skilladapt import fanout

    todo = store.pending(specs, rerun_stale=rerun_stale)
    fanout.run(
        functools.partial(_run_trial, fn),
        todo,
        address=address,
        workers=workers,
        threads_per_task=TRIAL_THREADS,
        memory_mb=TRIAL_MEMORY_MB,
        progress=progress,
        desc=desc,
        on_result=lambda _spec, rec: store.append(rec),
        done_before=len(specs) - len(todo),
    )
    return store.get(specs)


def spec_dict(spec: TrialSpec) -> dict[str, Any]:
    return asdict(spec)
