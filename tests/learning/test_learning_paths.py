"""The model cache's folder names follow what produced the models (no stale reuse)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from skilladapt import pipeline

learning = pytest.importorskip("skilladapt.sim.learning")


def test_cache_paths_change_with_the_config_and_share_unchanged_steps() -> None:
    root = Path("/tmp/x")
    base = learning.ModelPaths(root, "hammer", "rgb", "default")
    same = learning.ModelPaths(root, "hammer", "rgb", "default", pipeline.preset("default"))
    assert base.run == same.run and base.data == same.data
    cfg = pipeline.preset("default")
    cfg = replace(cfg, fine=replace(cfg.fine, size=cfg.fine.size + 16))
    changed = learning.ModelPaths(root, "hammer", "rgb", "default", cfg)
    assert changed.run != base.run  # retrain ...
    assert changed.data == base.data and changed.segmenters == base.segmenters  # ... on the same data
    budget = replace(pipeline.preset("default"), fine=replace(cfg.fine, size=cfg.fine.size - 16, budget_s=1.0))
    assert learning.ModelPaths(root, "hammer", "rgb", "default", budget).run == base.run  # a budget caps time only
    recollect = replace(pipeline.preset("default"), collect=replace(cfg.collect, n_samples=10))
    r = learning.ModelPaths(root, "hammer", "rgb", "default", recollect)
    assert r.data != base.data and r.run != base.run and r.segmenters != base.segmenters
    assert learning.ModelPaths(root, "hammer", "depth", "default").run != base.run
    assert learning.ModelPaths(root, "hammer", "rgb", "tiny").run != base.run
