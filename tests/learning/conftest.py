"""Shared fixtures of the learning tests: one thread for torch, a tiny trained pipeline per session."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
torch.set_num_threads(1)

import synthetic_rig as sr  # noqa: E402

from skilladapt.learning import pipeline  # noqa: E402


@pytest.fixture(scope="session")
def tiny_config() -> pipeline.PipelineConfig:
    return pipeline.PipelineConfig.tiny()


@pytest.fixture(scope="session")
def tiny_datasets(tmp_path_factory, tiny_config):
    root = tmp_path_factory.mktemp("learning_data")
    r, c = sr.make_rig(with_object=False)
    eef = pipeline.collect_eef(
        r, c, root / "eef", config=tiny_config.collect, R_world_eef=sr.DEFAULT_R_WORLD_EEF, progress=False
    )
    r, c = sr.make_rig()
    obj = pipeline.collect_object(
        r,
        c,
        root / "obj",
        object_name="hammer",
        config=tiny_config.collect,
        R_world_eef=sr.DEFAULT_R_WORLD_EEF,
        progress=False,
    )
    return eef, obj


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory, tiny_datasets, tiny_config):
    eef, obj = tiny_datasets
    model_dir = tmp_path_factory.mktemp("learning_models")
    pipeline.train_segmenters(obj.root, eef.root, model_dir, config=tiny_config, progress=False)
    stats = pipeline.train_alignment(obj.root, model_dir, config=tiny_config, progress=False)
    return model_dir, stats
