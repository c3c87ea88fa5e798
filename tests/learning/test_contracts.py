"""The typed contracts of the learning rooms: the versioned Bundle, the aligner's declared
capabilities, the servo-variant enums, compressed datasets and the device choice."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
import synthetic_rig as sr
import torch

from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.adaptation.aligner import (
    Alignment,
    FixedAligner,
    HasCameraReference,
    HasCorrectionBounds,
    HasReferencePose,
    RestartableAligner,
    capabilities,
)
from skilladapt.errors import CorruptStateError, InvalidInputError, LowConfidenceError, UnsafeFileError
from skilladapt.io import npz_bytes, parse_npz, sha256_bytes
from skilladapt.learning import pipeline
from skilladapt.learning.align.servo import ServoModels, ServoVariant, VisualServoAligner
from skilladapt.learning.bundle import BUNDLE, Bundle, BundleVersionError, bundle_complete, read_bundle, write_bundle
from skilladapt.learning.collect import collect
from skilladapt.learning.dataset import MANIFEST, Dataset
from skilladapt.learning.dataset_files import load_npz, npz_cap, npz_compressed_bytes
from skilladapt.learning.device import resolve_device
from skilladapt.learning.ranges import Ranges

RANGES = Ranges((0.03, 0.01, 0.02), (0.3, 0.3, 0.1))


# ---------------------------------------------------------------------------------------- bundle
def _bundle_json() -> dict:
    return {
        "format": "skilladapt-bundle",
        "object": "hammer",
        "modality": "rgb",
        "R_world_eef": np.eye(4).tolist(),
        "reference_area_px": 10.0,
        "reference_depth_m": None,
        "segmenter": "object_segmenter",
        "coarse": "f",
        "fine": "g",
        "servo": {"gain": 0.8},
        "symmetry": None,
        "complete": True,
    }


def test_a_bundle_without_a_version_is_version_1_and_round_trips(tmp_path):
    raw = _bundle_json() | {"use_fine": False, "written_by_a_newer_minor": [1, 2]}
    (tmp_path / BUNDLE).write_text(json.dumps(raw))
    b = read_bundle(tmp_path)
    assert b.version == 1 and b.object == "hammer" and b.use_fine is False and b.servo_models is ServoModels.F
    assert b.extra == {"written_by_a_newer_minor": [1, 2]}  # unknown keys are kept
    write_bundle(tmp_path, b)
    assert json.loads((tmp_path / BUNDLE).read_text()) == raw | {"version": 1}


def test_a_newer_bundle_version_is_refused_with_a_typed_error(tmp_path):
    (tmp_path / BUNDLE).write_text(json.dumps(_bundle_json() | {"version": 2}))
    with pytest.raises(BundleVersionError, match="version 2"):
        read_bundle(tmp_path)
    with pytest.raises(BundleVersionError):
        pipeline.load_aligner(tmp_path)
    for bad in ("1", 0, True, 1.5):
        (tmp_path / BUNDLE).write_text(json.dumps(_bundle_json() | {"version": bad}))
        with pytest.raises(CorruptStateError, match="version"):
            read_bundle(tmp_path)


@pytest.mark.parametrize(
    "key,bad", [("R_world_eef", [[1, 2]]), ("segmenter", 3), ("use_fine", "yes"), ("reference_area_px", "12")]
)
def test_malformed_bundle_fields_are_corrupt_state(tmp_path, key, bad):
    (tmp_path / BUNDLE).write_text(json.dumps(_bundle_json() | {key: bad}))
    with pytest.raises(CorruptStateError, match=key):
        read_bundle(tmp_path)


def test_bundle_defaults_and_completeness():
    b = Bundle.from_json({"object": "x", "modality": "rgb"}, "here")
    assert b.complete and b.fine is None and b.servo == {} and b.servo_models is ServoModels.F
    assert bundle_complete(b) and not bundle_complete({"complete": False}) and bundle_complete({})
    assert Bundle("x", "rgb", fine="g").servo_models is ServoModels.F_G
    assert Bundle("x", "rgb", fine="g", use_fine=True).servo_models == "f->g"
    with pytest.raises(BundleVersionError):
        write_bundle("/nonexistent", Bundle("x", "rgb", version=99))


# ---------------------------------------------------------------------------------------- enums
def test_servo_variants_are_their_strings():
    assert ServoVariant.F_G == "f->g servo" and ServoVariant.F_ONLY == "f-only servo"
    assert {ServoVariant.SINGLE_SHOT_F: 1}["single-shot f"] == 1 and ServoVariant("none") is ServoVariant.NONE
    assert json.dumps({ServoModels.F_G: [ServoVariant.F_G]}) == '{"f->g": ["f->g servo"]}'
    assert f"{ServoVariant.F_ONLY}" == "f-only servo" and str(ServoModels.F) == "f"
    assert ServoVariant.of("f->g") is ServoVariant.F_G and ServoVariant.of(ServoModels.F) is ServoVariant.F_ONLY


# ---------------------------------------------------------------------------------------- aligners
def test_capabilities_are_declared_not_probed():
    plain = FixedAligner(np.eye(4))
    caps = capabilities(plain)
    assert caps.reference_pose is None and caps.correction_bounds is None and caps.camera_reference is None
    assert not caps.restartable
    assert isinstance(VisualServoAligner.accepts_start_offset, bool) and VisualServoAligner.accepts_start_offset
    plain.R_world_eef = np.eye(4)  # type: ignore[attr-defined]
    plain.camera_reference = "ref"  # type: ignore[attr-defined]
    assert isinstance(plain, HasReferencePose) and isinstance(plain, HasCameraReference)
    assert not isinstance(plain, HasCorrectionBounds) and not isinstance(plain, RestartableAligner)
    caps = capabilities(plain)
    assert caps.camera_reference == "ref" and np.array_equal(caps.reference_pose, np.eye(4))


def test_an_aligner_taking_start_offset_without_declaring_it_is_not_asked_again():
    from mock_rig import BlankCamera, KinematicRobot

    class Undeclared:
        calls = 0

        def align(self, robot, camera, *, start_offset=None):
            Undeclared.calls += 1
            return Alignment(np.eye(4), 0.1, {})

    class Declared(Undeclared):
        accepts_start_offset = True

    for cls, calls in ((Undeclared, 1), (Declared, 3)):
        Undeclared.calls = 0
        adapter = GraspAdapter({"hammer": cls()}, min_confidence=0.5, realign_attempts=2)
        with pytest.raises(LowConfidenceError):
            adapter.deploy("hammer", KinematicRobot(), BlankCamera())
        assert Undeclared.calls == calls, cls


# ---------------------------------------------------------------------------------------- datasets
def _collect(root, n, modality="rgbd"):
    r, c = sr.make_rig((32, 32), modality=modality)
    return collect(r, c, root, n_samples=n, modality=modality, ranges=RANGES, chunk_size=4, progress=False)


def test_chunks_are_compressed_losslessly_and_old_uncompressed_datasets_still_read(tmp_path):
    ds = _collect(tmp_path / "d", 8)
    first, first_ref = ds.load(), ds.reference_frame()
    for entry in ds.manifest.chunks:
        with zipfile.ZipFile(ds.root / entry["file"]) as zf:
            assert {m.compress_type for m in zf.infolist()} == {zipfile.ZIP_DEFLATED}
    # rewrite every chunk and the reference as the old writer did (stored), the manifest's sha256 with them
    doc = json.loads((ds.root / MANIFEST).read_text())
    for entry in [*doc["chunks"], doc["reference"]]:
        path = ds.root / entry["file"]
        with np.load(path) as z:
            data = npz_bytes({k: z[k] for k in z.files})
        path.write_bytes(data)
        entry["sha256"] = sha256_bytes(data)
    (ds.root / MANIFEST).write_text(json.dumps(doc))
    old = Dataset.open(ds.root).load()
    for k in ("rgb", "depth", "label", "N", "T_world_eef", "index", "timestamp"):
        a, b = getattr(first, k), getattr(old, k)
        assert a.dtype == b.dtype and np.array_equal(a, b), k
    ref = Dataset.open(ds.root).reference_frame()
    assert np.array_equal(ref.depth, first_ref.depth) and np.array_equal(ref.rgb, first_ref.rgb)


def test_compressed_chunks_are_deterministic_and_a_flat_chunk_past_64x_still_reads(tmp_path):
    n, H, W = 16, 64, 64
    arrays = {
        "rgb": np.zeros((n, H, W, 3), np.uint8),
        "label": np.tile(np.eye(4), (n, 1, 1)),
        "N": np.tile(np.eye(4), (n, 1, 1)),
        "T_world_eef": np.tile(np.eye(4), (n, 1, 1)),
        "index": np.arange(n),
        "timestamp": np.zeros(n),
    }
    data = npz_compressed_bytes(arrays)
    assert data == npz_compressed_bytes(arrays)
    assert sum(a.nbytes for a in arrays.values()) > 64 * len(data)  # a flat image compresses past 64x
    with pytest.raises(UnsafeFileError):
        parse_npz(data, "flat")  # io's generic cap (64x) refuses it ...
    (tmp_path / "c.npz").write_bytes(data)
    cap = npz_cap("rgb", (H, W), n)  # ... a dataset file's cap is what its samples take
    z = load_npz(tmp_path / "c.npz", sha256_bytes(data), cap)
    assert all(np.array_equal(z[k], v) for k, v in arrays.items())
    with pytest.raises(UnsafeFileError):
        load_npz(tmp_path / "c.npz", None, npz_cap("rgb", (H, W), 1))  # more than one sample holds


# ---------------------------------------------------------------------------------------- device
def test_resolve_device():
    assert resolve_device(None) == torch.device("cpu") and resolve_device("CPU") == torch.device("cpu")
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")
    with pytest.raises(InvalidInputError, match="device"):
        resolve_device("tpu0")
    with pytest.raises(InvalidInputError):
        resolve_device("mps")
    if not torch.cuda.is_available():
        with pytest.raises(InvalidInputError, match="CUDA"):
            resolve_device("cuda")
