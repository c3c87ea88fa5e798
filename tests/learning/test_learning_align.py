"""Alignment network training, model files, input checks, and the end-to-end smoke run."""

from __future__ import annotations

import json

import numpy as np
import pytest
import synthetic_rig as sr
import torch

from skilladapt.errors import AlignmentError, CorruptStateError, InvalidInputError, ShapeError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps, corrective_transform
from skilladapt.learning import pipeline
from skilladapt.learning.align.model import AlignArch, AlignmentModel, AlignNet
from skilladapt.learning.align.train import AlignTrainConfig, build_training_set, train_alignment_model
from skilladapt.learning.augment import AugmentConfig, augment_batch, load_photo_backgrounds, procedural_backgrounds
from skilladapt.learning.modelio import InputSpec
from skilladapt.learning.segment.train import Segmenter
from skilladapt.protocols import Frame


@pytest.mark.parametrize("mod,ch", [("rgb", 3), ("depth", 1), ("rgbd", 4)])
def test_network_variants_shapes(mod, ch):
    net = AlignNet(AlignArch(in_channels=ch, size=32, widths=(8, 16, 32), hidden=32))
    assert net(torch.zeros(2, ch, 32, 32)).shape == (2, 6)
    shared = AlignNet(AlignArch(in_channels=ch, size=32, widths=(8, 16, 32), hidden=32, separate=False))
    assert sum(p.numel() for p in shared.parameters()) < sum(p.numel() for p in net.parameters())


def test_augmentation_occludes_replaces_background_and_jitters(tmp_path):
    g = torch.Generator().manual_seed(0)
    x = torch.rand(6, 4, 16, 16)
    x[:, 3] = 2.0  # the object's depth, far from any background depth (those lie in [0, 1))
    obj = torch.zeros(6, 16, 16, dtype=torch.bool)
    obj[:, 4:12, 4:12] = True
    eef = torch.zeros(16, 16, dtype=torch.bool)
    eef[6:8, :] = True
    bgs = torch.from_numpy(procedural_backgrounds(8, 16))
    cfg = AugmentConfig(p_black=0.0, p_occlusion_jitter=0.0)
    out = augment_batch(x, obj, eef, bgs, 3, cfg, g)
    assert out.shape == x.shape and torch.isfinite(out).all()
    assert not torch.allclose(out[:, :3, 0, 0], x[:, :3, 0, 0])  # background replaced
    assert (out[:, 3, 6:8, :] < 1.0).all()  # where the reference EEF occludes it: background depth
    seen = out[:, 3, 4:6, 4:12]  # visible object pixels keep their depth (noise, or dropped to 0)
    assert ((seen - 2.0).abs() < 0.2).float().mean() > 0.8 and ((seen == 0) | ((seen - 2.0).abs() < 0.2)).all()
    assert (out[:, 3][~obj] >= 0).all()
    import cv2

    cv2.imwrite(str(tmp_path / "a.png"), np.full((20, 30, 3), 128, np.uint8))
    photos = load_photo_backgrounds(tmp_path, 16)
    assert photos.shape[1:] == (3, 16, 16)


def test_occlusion_rotation_turns_the_reference_eef_mask_about_its_centroid():
    from skilladapt.learning.augment import _rotate

    m = torch.zeros(1, 1, 33, 33)
    m[0, 0, 15:18, 6:27] = 1.0  # a horizontal bar through the centre, 3 x 21 px
    g = torch.Generator().manual_seed(0)
    assert torch.equal(_rotate(m, g, 0.0, 90.0), m)
    assert torch.equal(g.get_state(), torch.Generator().manual_seed(0).get_state())  # off: no draws
    turned = _rotate(m.repeat(64, 1, 1, 1), g, 1.0, 90.0)
    ys, xs = torch.meshgrid(torch.arange(33.0), torch.arange(33.0), indexing="ij")
    area = turned.sum((1, 2, 3))
    assert ((area - 63).abs() <= 12).all()  # nearest-pixel rotation keeps the area
    cy = (turned[:, 0] * ys).sum((1, 2)) / area
    cx = (turned[:, 0] * xs).sum((1, 2)) / area
    assert ((cy - 16).abs() < 1.0).all() and ((cx - 16).abs() < 1.0).all()  # about the centroid
    # the bar's direction: second moments; angles spread over ±90°, so many bars end up steep
    vy = (turned[:, 0] * (ys - 16) ** 2).sum((1, 2)) / area
    vx = (turned[:, 0] * (xs - 16) ** 2).sum((1, 2)) / area
    assert (vy > vx).float().mean() > 0.3 and (vx > vy).float().mean() > 0.3


def test_an_opt_in_augmentation_that_is_off_hashes_as_before_it_existed():
    from dataclasses import asdict

    from skilladapt.learning.augment import hash_view

    off = asdict(AugmentConfig())
    assert "p_occlusion_rotate" not in hash_view(off) and "occlusion_rotate_deg" not in hash_view(off)
    assert hash_view(off) == {k: v for k, v in off.items() if k not in ("p_occlusion_rotate", "occlusion_rotate_deg")}
    on = asdict(AugmentConfig(p_occlusion_rotate=0.5))
    assert hash_view(on) == on
    a = AlignTrainConfig().fingerprint()
    assert AlignTrainConfig(augment=AugmentConfig(p_occlusion_rotate=0.5)).fingerprint() != a
    assert AlignTrainConfig(augment=AugmentConfig(occlusion_rotate_deg=45.0)).fingerprint() != a


def _rig_training_set(n, ranges, cfg):
    from skilladapt.learning.collect import collect

    r, c = sr.make_rig()
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        ds = collect(r, c, d, n_samples=n, object_name="hammer", ranges=ranges, progress=False)
        s = ds.load()
    truth = np.array([c.true_masks(T) for T in s.T_world_eef])
    ref = c.true_masks(sr.DEFAULT_R_WORLD_EEF)
    base = InputSpec("rgb", (96, 96), cfg.size)
    return build_training_set(s, truth == 2, ref == 1, base, ranges, cfg), ds


def test_alignment_model_trained_briefly_beats_the_identity():
    cfg = AlignTrainConfig(size=32, widths=(8, 16, 32), hidden=64, batch=16, lr=3e-3, epochs=30, n_backgrounds=32)
    ts, ds = _rig_training_set(320, pipeline.TINY_RANGES, cfg)
    m = train_alignment_model(
        ts, role="coarse", R_world_eef=ds.R_world_eef, object_name="hammer", config=cfg, progress=False
    )
    val, ident = m.stats["val"], m.stats["val_identity"]
    assert val["mm_mean"] < 0.5 * ident["mm_mean"], (val, ident)
    assert val["deg_mean"] < 0.5 * ident["deg_mean"], (val, ident)
    assert m.stats["img_per_s"] > 0


def test_training_resumes_from_its_checkpoint(tmp_path, monkeypatch):
    """A run interrupted after an epoch resumes from its safetensors + JSON checkpoint and ends
    bit-identical to an uninterrupted one; a finished run extended by an epoch continues its history."""
    import skilladapt.learning.align.train as train_mod
    from skilladapt.learning.checkpoint import checkpoint_files

    cfg = AlignTrainConfig(size=16, widths=(4, 8), hidden=16, batch=16, epochs=3, n_backgrounds=8)
    ts, ds = _rig_training_set(40, pipeline.TINY_RANGES, cfg)
    kw = {"role": "coarse", "R_world_eef": ds.R_world_eef, "object_name": "h", "progress": False}
    straight = train_alignment_model(ts, config=cfg, **kw)
    assert straight.stats["complete"] and straight.stats["stopped_by"] == "epochs"

    ck = tmp_path / "f.ckpt"
    saves = []
    real_save = train_mod.save_checkpoint

    def save_then_die(*a, **k):
        out = real_save(*a, **k)
        saves.append(out)
        if len(saves) == 2:
            raise KeyboardInterrupt  # killed right after epoch 2's checkpoint
        return out

    monkeypatch.setattr(train_mod, "save_checkpoint", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        train_alignment_model(ts, config=cfg, checkpoint=ck, **kw)
    monkeypatch.setattr(train_mod, "save_checkpoint", real_save)
    tensors, meta = checkpoint_files(ck)
    assert tensors.exists() and meta.exists() and not ck.exists()
    assert json.loads(meta.read_text())["meta"]["state"]["epoch"] == 2
    resumed = train_alignment_model(ts, config=cfg, checkpoint=ck, **kw)
    assert resumed.stats["history"] == straight.stats["history"]
    for k, v in straight.net.state_dict().items():
        assert torch.equal(v, resumed.net.state_dict()[k]), k

    more = AlignTrainConfig(**{**cfg.__dict__, "epochs": 4})
    m = train_alignment_model(ts, config=more, checkpoint=ck, **kw)
    assert m.stats["epochs"] == 4 and [h["epoch"] for h in m.stats["history"]] == [1, 2, 3, 4]


def test_an_old_pickled_checkpoint_is_deleted_unread(tmp_path, caplog):
    """A planted ``.ckpt`` pickle would run code when unpickled: it is never opened."""
    import pickle

    marker = tmp_path / "pwned"

    class Boom:
        def __reduce__(self):
            return (marker.write_text, ("ran",))

    cfg = AlignTrainConfig(size=16, widths=(4, 8), hidden=16, batch=16, epochs=1, n_backgrounds=8)
    ts, ds = _rig_training_set(40, pipeline.TINY_RANGES, cfg)
    ck = tmp_path / "f.ckpt"
    ck.write_bytes(pickle.dumps(Boom()))
    with caplog.at_level("WARNING"):
        m = train_alignment_model(
            ts, role="coarse", R_world_eef=ds.R_world_eef, object_name="h", config=cfg, checkpoint=ck, progress=False
        )
    assert not marker.exists() and not ck.exists() and m.stats["epochs"] == 1
    assert "old pickled checkpoint" in caplog.text


def test_a_damaged_checkpoint_is_ignored_and_training_starts_afresh(tmp_path, caplog):
    from skilladapt.learning.checkpoint import checkpoint_files

    cfg = AlignTrainConfig(size=16, widths=(4, 8), hidden=16, batch=16, epochs=1, n_backgrounds=8)
    ts, ds = _rig_training_set(40, pipeline.TINY_RANGES, cfg)
    kw = {"role": "coarse", "R_world_eef": ds.R_world_eef, "object_name": "h", "progress": False}
    ck = tmp_path / "f.ckpt"
    train_alignment_model(ts, config=cfg, checkpoint=ck, **kw)
    tensors, _ = checkpoint_files(ck)
    tensors.write_bytes(tensors.read_bytes()[:-10])
    more = AlignTrainConfig(**{**cfg.__dict__, "epochs": 2})
    with caplog.at_level("WARNING"):
        m = train_alignment_model(ts, config=more, checkpoint=ck, **kw)
    assert "cannot be resumed" in caplog.text and [h["epoch"] for h in m.stats["history"]] == [1, 2]


def test_a_budget_is_opt_in_and_labels_the_model_incomplete(tmp_path):
    """No wall-clock cap unless asked for; a run the cap stops says ``complete: False``."""
    assert AlignTrainConfig().budget_s is None
    cfg = AlignTrainConfig(size=16, widths=(4, 8), hidden=16, batch=16, epochs=50, n_backgrounds=8, budget_s=0.0)
    ts, ds = _rig_training_set(40, pipeline.TINY_RANGES, cfg)
    m = train_alignment_model(
        ts, role="coarse", R_world_eef=ds.R_world_eef, object_name="h", config=cfg, progress=False
    )
    assert m.stats["complete"] is False and m.stats["stopped_by"] == "budget_s" and m.stats["epochs"] < 50
    path = m.save(tmp_path / "f")
    assert json.loads(path.read_text())["training"]["complete"] is False


def test_end_to_end_smoke_on_the_synthetic_rig(tiny_models):
    model_dir, stats = tiny_models
    assert stats["coarse_stats"]["val"]["mm_mean"] < stats["coarse_stats"]["val_identity"]["mm_mean"]
    aligner = pipeline.load_aligner(model_dir, object_name="hammer", modality="rgb")
    rng = np.random.default_rng(5)
    errs, ident, failures = [], [], 0
    for _ in range(4):
        S = se3.random_uniform_box(rng, [0.02, 0.005, 0.012], np.deg2rad([12, 12, 3]))
        D = se3.random_uniform_box(rng, [0.02, 0.005, 0.012], np.deg2rad([12, 12, 3]))
        Xs = []
        for grasp in (S, D):
            robot, cam = sr.make_rig(T_eef_obj=grasp)
            try:
                a = aligner.align(robot, cam)
            except AlignmentError:  # a tiny model may diverge; the servo must then stop the robot
                assert robot.servo_commands, "diverged without stopping the robot"
                failures += 1
                break
            assert a.info["robot_seconds"] <= 5.5
            Xs.append(a.X_eef)
        if len(Xs) < 2:
            continue
        C = corrective_transform(*Xs)
        C_true = corrective_from_grasps(S, D)
        e = se3.inverse(C_true) @ C
        errs.append([np.linalg.norm(e[:3, 3]), se3.geodesic_angle(e[:3, :3])])
        ident.append([np.linalg.norm(C_true[:3, 3]), se3.geodesic_angle(C_true[:3, :3])])
    assert failures <= 1 and len(errs) >= 3
    errs, ident = np.mean(errs, 0), np.mean(ident, 0)
    # tiny config (seconds of training, 32² crops): loose bounds; see the report for the numbers
    # of a medium run. Better than no correction on both; the single shot of f is still better
    # than servoing at this model size (servoing moves the finger occlusion away from where
    # training put it).
    assert errs[1] < 0.8 * ident[1], (errs, ident)
    assert errs[0] < 1.0 * ident[0], (errs, ident)
    assert errs[0] < 0.02 and errs[1] < np.deg2rad(15)


def test_corrupted_or_mismatched_model_files_are_refused(tiny_models, tmp_path):
    model_dir, _ = tiny_models
    import shutil

    d = tmp_path / "m"
    shutil.copytree(model_dir, d)
    AlignmentModel.load(d / "f", object_name="hammer", modality="rgb")
    with pytest.raises(InvalidInputError, match="modality"):
        AlignmentModel.load(d / "f", modality="depth")
    with pytest.raises(InvalidInputError, match="object"):
        AlignmentModel.load(d / "f", object_name="spoon")
    with pytest.raises(InvalidInputError, match="input"):
        AlignmentModel.load(d / "f", input_spec=InputSpec("rgb", (96, 96), 64))
    with pytest.raises(InvalidInputError, match="object"):
        pipeline.load_aligner(d, object_name="spoon")
    with pytest.raises(InvalidInputError, match=r"role|segmenter"):
        Segmenter.load(d / "object_segmenter", role="eef")
    w = d / "f.safetensors"
    data = bytearray(w.read_bytes())
    data[-10] ^= 0x55
    w.write_bytes(bytes(data))
    with pytest.raises(CorruptStateError, match="corrupt"):
        AlignmentModel.load(d / "f")
    with pytest.raises(CorruptStateError):
        pipeline.load_aligner(d)
    m = json.loads((d / "g.json").read_text())
    m["version"] = 99
    (d / "g.json").write_text(json.dumps(m))
    with pytest.raises(CorruptStateError, match="version"):
        AlignmentModel.load(d / "g")
    (d / "object_segmenter.json").write_text("{not json")
    with pytest.raises(CorruptStateError, match="parsed"):
        Segmenter.load(d / "object_segmenter")


def test_wrong_size_or_modality_images_are_refused(tiny_models):
    model_dir, _ = tiny_models
    aligner = pipeline.load_aligner(model_dir)
    f = aligner.coarse
    good = Frame(rgb=np.zeros((96, 96, 3), np.uint8), depth=None)
    mask = np.ones((96, 96), bool)
    assert f.predict(good, mask).shape == (4, 4)
    with pytest.raises(ShapeError, match=r"\(96, 96\)"):
        f.predict(Frame(rgb=np.zeros((64, 64, 3), np.uint8), depth=None), mask)
    with pytest.raises(InvalidInputError, match="RGB"):
        f.predict(Frame(rgb=None, depth=np.ones((96, 96), np.float32)), mask)
    with pytest.raises(ShapeError, match="uint8"):
        f.predict(Frame(rgb=np.zeros((96, 96, 3), np.float32), depth=None), mask)
    with pytest.raises(ShapeError):
        aligner.segmenter.predict(Frame(rgb=np.zeros((96, 95, 3), np.uint8), depth=None))
    with pytest.raises(InvalidInputError):
        f.predict_inputs(np.zeros((1, 1, 32, 32), np.float32))


def test_a_budget_cut_bundle_says_incomplete_keeps_its_checkpoint_and_resumes(
    tmp_path, tiny_datasets, tiny_models, tiny_config, caplog
):
    """train_alignment: a model an opt-in budget stops leaves ``complete: false`` in the bundle and
    its checkpoint in place; run again without the budget it resumes and the bundle is complete."""
    import shutil
    from dataclasses import replace

    from skilladapt.learning.checkpoint import checkpoint_files

    _, obj = tiny_datasets
    models, _ = tiny_models
    d = tmp_path / "models"
    d.mkdir()
    for name in ("eef_segmenter", "object_segmenter"):
        for ext in (".json", ".safetensors"):
            shutil.copy2(models / f"{name}{ext}", d / f"{name}{ext}")
    coarse = replace(tiny_config.coarse, epochs=3, budget_s=0.05)
    cfg = replace(tiny_config, coarse=coarse)
    stats = pipeline.train_alignment(obj.root, d, config=cfg, progress=False, train_fine=False)
    bundle = json.loads((d / pipeline.BUNDLE).read_text())
    assert stats["complete"] is False and bundle["complete"] is False and not pipeline.bundle_complete(bundle)
    assert json.loads((d / "f.json").read_text())["training"]["stopped_by"] == "budget_s"
    assert all(p.exists() for p in checkpoint_files(d / "f.ckpt"))
    with caplog.at_level("WARNING"):
        pipeline.load_aligner(d)  # still loads, with a warning
    assert "complete=false" in caplog.text
    stats = pipeline.train_alignment(
        obj.root, d, config=replace(cfg, coarse=replace(coarse, budget_s=None)), progress=False, train_fine=False
    )
    bundle = json.loads((d / pipeline.BUNDLE).read_text())
    assert stats["complete"] is True and bundle["complete"] is True and stats["coarse_stats"]["epochs"] == 3
    assert not any(p.exists() for p in checkpoint_files(d / "f.ckpt"))
