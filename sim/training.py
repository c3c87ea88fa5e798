"""Training many objects at once: one (object, modality) pipeline per Ray task (docs/ray.md).

:func:`train_objects` runs :func:`skilladapt.sim.learning.ensure_models` per (object, modality) as tasks
of :func:`skilladapt.fanout.run`, each declaring ``threads_per_task`` CPUs and training with that many
torch threads (so two trainings never share a core), all writing into one model root on a file system
the workers share; ``skilladapt train --objects A B ... [--ray-address ADDR]`` calls it. Locally
(no address) a Ray instance sized to the machine runs them; ``workers <= 1`` trains in-process.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

from skilladapt import fanout


def _train_one(job: tuple[str, str, str, str, Any]) -> dict[str, Any]:
    """One (object, modality) on a worker: :func:`skilladapt.sim.learning.ensure_models` into the shared root."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from skilladapt.sim import learning

    obj, modality, preset, root, scene = job
    t0 = time.perf_counter()
    models = learning.ensure_models(obj, modality, preset=preset, root=Path(root), scene=scene, progress=False)
    import torch

    return {
        "object": obj,
        "modality": modality,
        "models": str(models),
        "seconds": time.perf_counter() - t0,
        "threads": int(torch.get_num_threads()),
        "pid": os.getpid(),
    }


def _eef_ready(modality: str, preset: str, root: Path, scene: Any) -> bool:
    """Whether the modality's shared EEF collection and segmenter (one per robot and camera, used by
    every object) are already in ``root``: then its objects can train side by side from the start."""
    from skilladapt.sim import learning

    _, paths = learning._run_paths("eef", modality, preset, root, None, scene)
    return paths.eef_segmenter.is_dir() and (paths.eef_data / "manifest.json").exists()


def train_objects(
    objects: Sequence[str],
    modalities: Sequence[str],
    preset: str = "default",
    *,
    address: str | None = None,
    workers: int | None = None,
    threads_per_task: int = 2,
    models_root: str | Path | None = None,
    scene: Any = None,
    progress: bool = True,
) -> dict[tuple[str, str], Path]:
    """Train (or load) the models of every (object, modality) as Ray tasks of ``threads_per_task`` CPUs;
    returns their model dirs. Each task's torch threads are its declared CPUs, so with 2 cores and
    ``threads_per_task=2`` one trains at a time. ``models_root`` (default
    :data:`skilladapt.sim.learning.DEFAULT_ROOT`) must be on a file system every worker shares.

    The EEF data and segmenter of a modality are shared by all objects and written by the first
    training that needs them: when they are not cached yet, one object per modality trains first
    and the others follow, so two workers never write the same shared folder."""
    from tqdm.auto import tqdm

    from skilladapt.sim import learning

    root = Path(models_root if models_root is not None else learning.DEFAULT_ROOT).resolve()
    jobs = [
        (str(o), str(m), preset, str(root), scene) for o in dict.fromkeys(objects) for m in dict.fromkeys(modalities)
    ]
    leaders: list[Any] = []
    for m in dict.fromkeys(modalities):
        if not _eef_ready(m, preset, root, scene):
            leaders.append(next(j for j in jobs if j[1] == m))
    waves = [w for w in (leaders, [j for j in jobs if j not in leaders]) if w]
    out: dict[tuple[str, str], Path] = {}

    def done(job: Any, r: dict[str, Any]) -> None:
        out[(r["object"], r["modality"])] = Path(r["models"])
        what = f"{r['object']} / {r['modality']} ({preset})"
        tqdm.write(f"[train] {what}: {r['seconds']:.0f} s, {r['threads']} threads -> {r['models']}", file=sys.stderr)

    for i, wave in enumerate(waves):
        names = ", ".join(f"{j[0]}/{j[1]}" for j in wave)
        tqdm.write(f"[train] {'shared EEF steps first: ' if wave is leaders else ''}{names}", file=sys.stderr)
        fanout.run(
            _train_one,
            wave,
            address=address,
            workers=workers,
            threads_per_task=threads_per_task,
            progress=progress,
            desc="train",
            on_result=done,
            done_before=sum(len(w) for w in waves[:i]),
        )
    return out
