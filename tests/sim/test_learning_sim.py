"""The learning pipeline on the simulated Sawyer, tiny preset: collect, segment, train, calibrate,
then adapt through the GraspAdapter (about two minutes on one core)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.geometry import se3
from skilladapt.learning import pipeline
from skilladapt.learning.confidence import ConfidenceModel


@pytest.fixture(scope="module")
def tiny_sim_models(tmp_path_factory):
    import torch

    from skilladapt.sim.learning import ensure_models

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("sim_models")
    return ensure_models("hammer", "rgb", preset="tiny", root=root, progress=False), root


def test_pipeline_writes_every_artifact_and_its_timings(tiny_sim_models):
    model_dir, _ = tiny_sim_models
    for name in (
        "bundle.json",
        "f.safetensors",
        "g.safetensors",
        "object_segmenter.safetensors",
        "object_reference_mask.npy",
        "confidence.json",
        "segmentation_eval.json",
        "timings.json",
        "camera_reference.json",
        "camera_reference.png",
        "rig.json",
    ):
        assert (model_dir / name).exists(), name
    from skilladapt.learning.pipeline import load_aligner

    assert load_aligner(model_dir).camera_reference is not None  # the adapter checks the camera with it
    t = json.loads((model_dir / "timings.json").read_text())
    for k in ("collect_eef_s", "collect_object_s", "segmenters_s", "alignment_s", "calibrate_s", "total_s"):
        assert t[k] > 0, k


def test_paired_segmentation_targets_match_the_simulators_masks(tiny_sim_models):
    """The method never sees the simulator's masks; measured against them, the paired targets are
    near-perfect and the tiny segmenter is far better than nothing (a shortcut EEF segmenter gave 0.07)."""
    model_dir, _ = tiny_sim_models
    e = json.loads((model_dir / "segmentation_eval.json").read_text())
    assert e["targets"]["paired_fraction"] == 1.0
    assert e["targets_iou"]["mean"] > 0.85, e["targets_iou"]
    assert e["object_segmenter_iou"]["mean"] > 0.6, e["object_segmenter_iou"]


def test_sim_models_adapt_through_the_grasp_adapter(tiny_sim_models):
    from skilladapt.sim.camera import SimCamera
    from skilladapt.sim.learning import reference_grasp
    from skilladapt.sim.objects import get_object
    from skilladapt.sim.robot import SimRobot
    from skilladapt.sim.scene import SceneConfig, build_world

    model_dir, _ = tiny_sim_models
    aligner = pipeline.load_aligner(model_dir, object_name="hammer", modality="rgb")
    assert isinstance(aligner.confidence_model, ConfidenceModel)
    R = reference_grasp("hammer")
    S = R @ se3.from_xyz_rotvec([0.01, 0.0, 0.0, 0.0, 0.1, 0.0])
    D = R @ se3.from_xyz_rotvec([-0.01, 0.0, 0.0, 0.0, -0.1, 0.0])
    with build_world(SceneConfig(), obj=get_object("hammer"), T_eef_obj=R) as world:
        robot, camera = SimRobot(world), SimCamera(world, "rgb")
        adapter = GraspAdapter({"hammer": aligner}, min_confidence=0.0)  # a tiny model: measured here, not trusted
        world.set_grasp(S)
        s = adapter.record_skill_grasp("hammer_nail", "hammer", robot, camera)
        world.set_grasp(D)
        d = adapter.deploy("hammer", robot, camera)
        C = adapter.correction("hammer_nail").C_eef
    C_true = S @ se3.inverse(D)
    err = se3.inverse(C_true) @ C
    assert np.isfinite(C).all() and 0.0 <= s.confidence <= 1.0 and "signals" in d.info
    # a tiny model: better than no correction (the true C is 2 cm / 11.5 deg)
    assert np.linalg.norm(err[:3, 3]) < 0.8 * np.linalg.norm(C_true[:3, 3])
    assert se3.geodesic_angle(err[:3, :3]) < 0.8 * se3.geodesic_angle(C_true[:3, :3])


def test_demo_runs_on_the_tiny_models_and_reports_what_it_measured(tiny_sim_models, tmp_path):
    """The README's main job, on the tiny models of this module (reused, not retrained)."""
    from skilladapt.sim.demo import run_demo

    _, root = tiny_sim_models
    s = run_demo(
        preset="tiny", modality="rgb", artifacts=root, out_dir=tmp_path, video=False, progress=False, servo_budget_s=2.0
    )
    assert set(s["outcomes"]) == {"without_adaptation", "with_adaptation"}
    assert all(isinstance(v, bool) for v in s["outcomes"].values())
    assert np.isfinite(s["C_error_translation_mm"]) and np.isfinite(s["C_error_angle_deg"])
    assert all(0.0 <= c <= 1.0 for c in s["confidence"].values())
    assert s["learning_times_s"]["total_s"] > 0
    assert (tmp_path / "summary.json").exists() and (tmp_path / "demo.png").exists()


def test_eef_segmenter_is_cached_once_per_robot_and_a_refused_segmentation_is_remembered(tiny_sim_models, monkeypatch):
    from dataclasses import replace

    from skilladapt.errors import SegmentationQualityError
    from skilladapt.sim import learning

    _, root = tiny_sim_models
    assert (learning.ModelPaths(root, "hammer", "rgb", "tiny").eef_segmenter / "eef_segmenter.json").exists()
    cfg = pipeline.preset("tiny")
    cfg = replace(cfg, segmenter=replace(cfg.segmenter, steps=4))  # new segmenters, the same data
    calls = []

    def refuse(*args, **kwargs):
        calls.append(kwargs.get("eef_segmenter"))
        raise SegmentationQualityError("object segmenter of 'hammer': 90 % of the target masks are empty")

    monkeypatch.setattr(pipeline, "train_segmenters", refuse)
    for _ in range(2):
        with pytest.raises(SegmentationQualityError, match="90 % of the target masks are empty"):
            learning.ensure_models("hammer", "rgb", preset="tiny", root=root, config=cfg, progress=False)
    assert len(calls) == 1  # the second call read the recorded refusal instead of training again
    assert (
        calls[0] is not None
        and calls[0].parent == learning.ModelPaths(root, "hammer", "rgb", "tiny", cfg).eef_segmenter
    )
    paths = learning.ModelPaths(root, "hammer", "rgb", "tiny", cfg)
    assert not paths.segmenters.with_name(paths.segmenters.name + ".tmp").exists()  # no half-made cache left


def test_collect_train_and_align_commands_on_the_tiny_models(tiny_sim_models, tmp_path, capsys):
    """``skilladapt collect | train | align`` reuse the cache; align reports X, its confidence and its error."""
    from skilladapt.cli import main

    model_dir, root = tiny_sim_models
    common = ["--object", "hammer", "--preset", "tiny", "--artifacts", str(root), "--no-progress"]
    assert main(["collect", *common]) == 0
    out = capsys.readouterr().out
    assert "empty gripper: 400 samples (rgb)" in out and "hammer: 400 samples (rgb)" in out
    assert main(["train", *common]) == 0
    out = capsys.readouterr().out
    assert f"models: {model_dir}" in out and "servo models: f" in out
    res = tmp_path / "align.json"
    assert main(["align", *common, "--slide-mm", "10", "--pitch-deg", "8", "--json", str(res)]) == 0
    r = json.loads(res.read_text())
    assert r["object"] == "hammer" and 0.0 <= r["confidence"] <= 1.0 and np.isfinite(r["error_mm"])
    assert r["servo_models"] in ("f", "f->g") and r["robot_seconds"] > 0
    # the truth the error is measured against: X = R · D⁻¹ for this grasp
    X = np.array(r["X_eef"])
    assert np.linalg.norm(X[:3, 3]) > 0.002  # it moved: a 10 mm slide is not the identity
    assert main(["align", *common, "--modality", "depth"]) == 2  # no depth models here: says how to train them
    assert "skilladapt train --object hammer --modality depth --preset tiny" in capsys.readouterr().out


def test_a_grasp_family_declared_at_training_reaches_align(tiny_sim_models, tmp_path, capsys):
    """``train --grasp-family planar`` declares it beside the cached models (nothing retrained); ``align``
    then reports the alignment projected onto it; ``--grasp-family none`` withdraws it."""
    from skilladapt.cli import main
    from skilladapt.learning.bundle import read_grasp_family, write_grasp_family

    model_dir, root = tiny_sim_models
    common = ["--object", "hammer", "--preset", "tiny", "--artifacts", str(root), "--no-progress"]
    try:
        assert main(["train", *common, "--grasp-family", "planar"]) == 0
        assert "grasp family: planar, closing axis E y" in capsys.readouterr().out
        res = tmp_path / "align.json"
        assert main(["align", *common, "--slide-mm", "10", "--pitch-deg", "8", "--json", str(res)]) == 0
        assert "projected onto the grasp family declared with the models" in capsys.readouterr().out
        r = json.loads(res.read_text())
        assert r["grasp_family"] == "planar, closing axis E y" and r["grasp_family_dropped_mm"] >= 0
        assert np.array(r["X_eef"])[1, 3] == 0.0  # no translation along the closing axis
        assert main(["models", "show", str(model_dir)]) == 0
        assert "grasp family: planar, closing axis E y" in capsys.readouterr().out
        assert main(["train", *common, "--grasp-family", "none"]) == 0
        assert "grasp family: none declared" in capsys.readouterr().out and read_grasp_family(model_dir) is None
    finally:
        write_grasp_family(model_dir, None)  # the session's shared models are left as they were


def test_train_several_objects_at_once_through_ray(tiny_sim_models, capsys):
    """``skilladapt train --objects hammer wrench`` on a local Ray instance of 2 workers: the cached hammer
    is reused, the wrench trains in a worker (1 torch thread), both model folders are complete."""
    pytest.importorskip("ray", reason="ray is not installed (the [ray] extra)")
    from skilladapt.cli import main
    from skilladapt.learning.bundle import bundle_complete, read_bundle
    from skilladapt.sim import learning

    model_dir, root = tiny_sim_models
    argv = ["train", "--objects", "hammer", "wrench", "--preset", "tiny", "--modality", "rgb"]
    argv += ["--artifacts", str(root), "--workers", "2", "--threads-per-task", "1", "--no-progress"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert f"models of hammer (rgb): {model_dir.resolve()}" in out
    wrench = learning.ModelPaths(root, "wrench", "rgb", "tiny").models
    assert f"models of wrench (rgb): {wrench.resolve()}" in out
    assert bundle_complete(read_bundle(wrench))
