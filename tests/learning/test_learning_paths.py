"""The model cache's folder names follow what produced the models (no stale reuse)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from skilladapt.learning import pipeline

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


def test_cache_paths_change_with_the_rig_and_the_object() -> None:
    """A moved camera or another scene is a new folder for every step; the default scene is the default."""
    from skilladapt.sim.scene import CameraConfig, SceneConfig

    root = Path("/tmp/x")
    base = learning.ModelPaths(root, "hammer", "rgb", "default")
    assert learning.ModelPaths(root, "hammer", "rgb", "default", scene=SceneConfig()).run == base.run
    moved = learning.ModelPaths(
        root, "hammer", "rgb", "default", scene=SceneConfig(camera=CameraConfig(pos=(0.467, 0.530, 0.955)))
    )
    for attr in ("data", "eef_data", "run", "segmenters", "eef_segmenter"):
        assert getattr(moved, attr) != getattr(base, attr), attr
    # the EEF-only steps are once per robot and camera: shared by every object of one rig
    wrench = learning.ModelPaths(root, "wrench", "rgb", "default")
    assert wrench.eef_data == base.eef_data and wrench.eef_segmenter == base.eef_segmenter
    assert learning.object_fingerprint("hammer") != learning.object_fingerprint("wrench")
    assert learning.scene_fingerprint(SceneConfig()) == learning.scene_fingerprint(SceneConfig())


def test_the_model_cache_never_takes_an_incomplete_model_for_a_finished_one(tmp_path) -> None:
    """``models_ready`` (and the segmenter caches' check) refuse models an opt-in budget cut short."""
    import json

    paths = learning.ModelPaths(tmp_path, "hammer", "rgb", "tiny")
    assert not learning.models_ready(paths)
    paths.models.mkdir(parents=True)
    bundle = {"format": "skilladapt-bundle", "object": "hammer", "modality": "rgb"}
    (paths.models / pipeline.BUNDLE).write_text(json.dumps(bundle))
    (paths.models / "f.json").write_text(json.dumps({"training": {"complete": True}}))
    assert learning.models_ready(paths)  # a bundle written before the flag existed is complete
    (paths.models / pipeline.BUNDLE).write_text(json.dumps(bundle | {"complete": False}))
    assert not learning.models_ready(paths)
    (paths.models / pipeline.BUNDLE).write_text(json.dumps(bundle | {"complete": True}))
    (paths.models / "object_segmenter.json").write_text(json.dumps({"training": {"complete": False}}))
    assert not learning.models_ready(paths)
    assert not learning._complete(paths.models, ["object_segmenter.json"])
    assert not learning._complete(paths.models, ["absent.json"])
