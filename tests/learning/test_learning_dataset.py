"""Resumable, checksummed datasets (Algorithm 1's collection)."""

from __future__ import annotations

import numpy as np
import pytest
import synthetic_rig as sr

from skilladapt.errors import CorruptStateError, InvalidInputError
from skilladapt.geometry import se3
from skilladapt.io import sha256_file
from skilladapt.learning.collect import collect, sample_displacement
from skilladapt.learning.dataset import Dataset, Ranges

RANGES = Ranges((0.03, 0.01, 0.02), (0.3, 0.3, 0.1))


def _collect(root, n, interrupt_after=None, **kw):
    r, c = sr.make_rig((48, 48), interrupt_after=interrupt_after)
    return (
        collect(r, c, root, n_samples=n, object_name="hammer", ranges=RANGES, chunk_size=8, progress=False, **kw),
        r,
        c,
    )


def test_collection_labels_are_inverse_displacements(tmp_path):
    ds, r, _c = _collect(tmp_path / "d", 12)
    s = ds.load()
    assert len(ds) == 12 and ds.manifest.complete
    R = ds.R_world_eef
    for i in range(12):
        np.testing.assert_allclose(s.label[i] @ s.N[i], np.eye(4), atol=1e-9)
        np.testing.assert_allclose(R @ s.N[i], s.T_world_eef[i], atol=1e-9)
        np.testing.assert_allclose(s.N[i], sample_displacement(0, i, RANGES, RANGES.scaled(0.25), 0.35), atol=1e-9)
    assert RANGES.contains(s.N).all()
    assert s.rgb.shape == (12, 48, 48, 3) and s.depth is None
    ref = ds.reference_frame()
    assert ref.rgb.shape == (48, 48, 3)
    np.testing.assert_allclose(r.eef_pose(), R)  # ends at the reference pose


def test_interrupted_collection_resumes_with_right_count_and_checksums(tmp_path):
    root = tmp_path / "d"
    # reference capture + 13 samples succeed, the 15th capture raises KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        _collect(root, 30, interrupt_after=14)
    partial = Dataset.open(root)
    assert not partial.manifest.complete
    assert len(partial) == 8  # one chunk folded, 5 more in the journal
    assert len(list((root / "journal").glob("s_*.npz"))) == 5
    ds, _, _ = _collect(root, 30)
    assert len(ds) == 30 and ds.manifest.complete
    assert not list((root / "journal").glob("s_*.npz"))
    for c in ds.manifest.chunks:
        assert sha256_file(root / c["file"]) == c["sha256"]
    s = ds.load()
    np.testing.assert_array_equal(s.index, np.arange(30))
    # identical to an uninterrupted collection (per-sample seeding)
    ref, _, _ = _collect(tmp_path / "ref", 30)
    np.testing.assert_allclose(ref.load().N, s.N, atol=1e-12)


def test_resume_with_other_settings_is_refused(tmp_path):
    root = tmp_path / "d"
    _collect(root, 5)
    with pytest.raises(InvalidInputError, match="seed"):
        _collect(root, 8, seed=3)


def test_the_rig_is_recorded_and_a_resume_under_another_rig_is_refused(tmp_path):
    root = tmp_path / "d"
    rig = {"fingerprint": {"scene": "aaaa", "object": "bbbb"}, "scene": {"camera": {"pos": [0.4, -0.5, 0.9]}}}
    with pytest.raises(KeyboardInterrupt):
        _collect(root, 12, interrupt_after=4, rig=rig)
    assert Dataset.open(root).manifest.extra["rig"] == rig
    moved = {**rig, "fingerprint": {"scene": "cccc", "object": "bbbb"}}
    with pytest.raises(InvalidInputError, match="rig"):
        _collect(root, 12, rig=moved)
    assert len(_collect(root, 12, rig=rig)[0]) == 12  # the same rig resumes


def test_corrupt_chunk_is_reported_by_name(tmp_path):
    ds, _, _ = _collect(tmp_path / "d", 10)
    chunk = ds.root / ds.manifest.chunks[0]["file"]
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    with pytest.raises(CorruptStateError, match=r"chunk_00000\.npz"):
        Dataset.open(ds.root)
    with pytest.raises(CorruptStateError, match=r"chunk_00000\.npz"):
        Dataset(ds.root, ds.manifest).load()


def test_depth_and_rgbd_datasets(tmp_path):
    for mod in ("depth", "rgbd"):
        r, c = sr.make_rig((32, 32), modality=mod)
        ds = collect(r, c, tmp_path / mod, n_samples=4, modality=mod, ranges=RANGES, progress=False)
        s = ds.load()
        assert s.depth.shape == (4, 32, 32) and s.depth.dtype == np.float32
        assert (s.rgb is None) == (mod == "depth")


def test_frames_without_the_modality_are_refused(tmp_path):
    r, c = sr.make_rig((32, 32), modality="rgb")
    with pytest.raises(InvalidInputError, match="depth"):
        collect(r, c, tmp_path / "d", n_samples=2, modality="depth", ranges=RANGES, progress=False)


def test_unreachable_poses_are_redrawn(tmp_path):
    r, c = sr.make_rig((32, 32))
    calls = {"n": 0}

    def flaky_move(T):
        calls["n"] += 1
        if calls["n"] % 3 == 0:
            from skilladapt.errors import UnreachablePoseError

            raise UnreachablePoseError("joint limit")
        r.move_eef_to(T)

    ds = collect(r, c, tmp_path / "d", n_samples=6, ranges=RANGES, move=flaky_move, progress=False)
    assert len(ds) == 6 and ds.manifest.extra["skipped"] >= 1
    s = ds.load()
    np.testing.assert_allclose(se3.inverse(s.N[0]), s.label[0], atol=1e-12)
