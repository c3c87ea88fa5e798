"""Files the SDK reads cannot run code, leave their directory, hang the reader or escape as bare errors.

* every path a manifest names is confined to its directory (no ``..``, no absolute path, no
  symlink out), a regular file (a FIFO or a directory is refused without blocking), size-capped;
* every truncated or corrupted file of every kind raises a typed ``SkillAdaptError``;
* a dataset interrupted at any OS call of its writing (including every step of ``flush()``)
  resumes and ends byte-identical to an uninterrupted one;
* no pickle: an old ``.ckpt`` is deleted unread (see tests/learning/test_learning_align.py for the
  training side).
"""

from __future__ import annotations

import json
import os
import shutil
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from skilladapt.adaptation.skills import DomeSkill, PoseTrajectory, TwistSequence, load_skill, save_skill
from skilladapt.errors import CorruptStateError, SkillAdaptError, UnsafeFileError
from skilladapt.geometry import se3
from skilladapt.io import read_bytes, resolve_inside
from skilladapt.learning import pipeline
from skilladapt.learning.align.model import AlignArch, AlignmentModel, AlignNet
from skilladapt.learning.checkpoint import checkpoint_files, load_checkpoint, save_checkpoint
from skilladapt.learning.dataset import Dataset, DatasetWriter, Ranges
from skilladapt.learning.modelio import InputSpec
from skilladapt.learning.segment.train import Segmenter
from skilladapt.learning.segment.unet import UNet
from skilladapt.protocols import Frame

RES = (12, 16)
RANGES = Ranges((0.01, 0.01, 0.01), (0.1, 0.1, 0.1))


def _no_hang(fn: Callable[[], Any], timeout_s: float = 20.0) -> Any:
    """Run ``fn`` in a daemon thread: a reader that blocks (a FIFO) fails the test instead of hanging it."""
    out: dict[str, Any] = {}

    def run() -> None:
        try:
            out["value"] = fn()
        except BaseException as e:
            out["error"] = e

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout_s)
    assert not t.is_alive(), "the reader blocked"
    if "error" in out:
        raise out["error"]
    return out.get("value")


# --------------------------------------------------------------------------------------------
# the path rule
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "rel", ["../outside.bin", "/etc/passwd", "a/../../outside.bin", "", ".", "a//b", "./a.bin", "a\\b", None, 7]
)
def test_manifest_paths_must_stay_inside_their_directory(tmp_path, rel):
    root = tmp_path / "root"
    (root / "a").mkdir(parents=True)
    (tmp_path / "outside.bin").write_bytes(b"x")
    (root / "a.bin").write_bytes(b"x")
    with pytest.raises(UnsafeFileError):
        resolve_inside(root, rel, 100)


def test_symlinks_out_fifos_directories_and_big_files_are_refused(tmp_path):
    root = tmp_path / "root"
    root.mkdir()
    (tmp_path / "secret").write_bytes(b"s")
    (root / "link").symlink_to(tmp_path / "secret")
    (root / "inner").write_bytes(b"12345")
    (root / "link_in").symlink_to(root / "inner")
    (root / "dir").mkdir()
    os.mkfifo(root / "fifo")
    assert resolve_inside(root, "inner", 5) == (root / "inner").resolve()
    assert resolve_inside(root, "link_in", 5) == (root / "inner").resolve()  # a symlink inside is fine
    for rel, rule in (("link", "outside"), ("dir", "directory"), ("fifo", "FIFO")):
        with pytest.raises(UnsafeFileError, match=rule):
            resolve_inside(root, rel, 100)
    with pytest.raises(UnsafeFileError, match="at most 4"):
        resolve_inside(root, "inner", 4)
    with pytest.raises(CorruptStateError, match="missing"):
        resolve_inside(root, "absent", 4)
    with pytest.raises(UnsafeFileError, match="FIFO"):
        _no_hang(lambda: read_bytes(root / "fifo", 100))  # opened non-blocking, refused on the descriptor


# --------------------------------------------------------------------------------------------
# a small dataset, written and resumed
# --------------------------------------------------------------------------------------------


def _frame(i: int) -> Frame:
    rng = np.random.default_rng(1000 + i)
    return Frame(
        rgb=rng.integers(0, 255, (*RES, 3), dtype=np.uint8), depth=rng.random(RES).astype(np.float32), timestamp=i
    )


def _N(i: int) -> np.ndarray:
    return se3.random_uniform_box(np.random.default_rng(100 + i), [0.01] * 3, [0.1] * 3)


def _collect(root: Path, n: int = 7, chunk: int = 3) -> None:
    """What skilladapt.learning.collect does with a writer: create or resume, reference, samples, finalize."""
    if (root / "manifest.json").exists():
        w = DatasetWriter.open(root)
    else:
        w = DatasetWriter.create(
            root,
            kind="object",
            object_name="x",
            modality="rgbd",
            resolution=RES,
            R_world_eef=np.eye(4),
            ranges=RANGES,
            fine_ranges=None,
            seed=0,
            target_count=n,
            chunk_size=chunk,
        )
    if not w.has_reference:
        w.set_reference(_frame(-1), np.eye(4))
    while w.count < n:
        i = w.count
        w.append(_frame(i), _N(i), np.eye(4))
    w.finalize()


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


class _CrashError(OSError):
    pass


class _Injector:
    """Counts the OS calls that write, rename, sync, open or delete files; from the ``fail_at``-th on,
    every one raises (the process is as good as dead: no clean-up handler gets through either)."""

    CALLS = ("open", "replace", "rename", "fsync", "unlink", "remove")

    def __init__(self, monkeypatch: pytest.MonkeyPatch, fail_at: int | None) -> None:
        self.n, self.fail_at, self.mp = 0, fail_at, monkeypatch
        for name in self.CALLS:
            monkeypatch.setattr(os, name, self._wrap(getattr(os, name)))

    def _wrap(self, real: Callable[..., Any]) -> Callable[..., Any]:
        def call(*a: Any, **k: Any) -> Any:
            self.n += 1
            if self.fail_at is not None and self.n >= self.fail_at:
                raise _CrashError(f"injected failure at OS call {self.n}")
            return real(*a, **k)

        return call

    def stop(self) -> None:
        self.mp.undo()


def test_a_dataset_interrupted_at_any_os_call_resumes_and_ends_identical(tmp_path, monkeypatch):
    """Every OS call of a whole collection (create, reference, 7 appends, the three flushes, finalize)
    is made to fail in turn; the dataset then resumes and ends byte-identical to an uninterrupted one."""
    ref = tmp_path / "ref"
    counter = _Injector(monkeypatch, None)
    _collect(ref)
    counter.stop()
    total = counter.n
    want = _tree(ref)
    assert total > 40 and not list((ref / "journal").iterdir())
    flush_steps = 0
    for k in range(1, total + 1):
        root = tmp_path / f"run{k}"
        inj = _Injector(monkeypatch, k)
        with pytest.raises((OSError, CorruptStateError)) as crash:  # a failed read comes as CorruptStateError
            _collect(root)
        inj.stop()
        assert isinstance(crash.value, _CrashError) or isinstance(crash.value.__cause__, _CrashError)
        journal = sorted(p.name for p in (root / "journal").glob("s_*.npz")) if (root / "journal").exists() else []
        if (root / "manifest.json").exists():
            m = json.loads((root / "manifest.json").read_text())
            if any(int(j[2:10]) < m["count"] for j in journal):
                flush_steps += 1  # crashed between the manifest rewrite and the journal's removal
        _collect(root)
        assert _tree(root) == want, f"interrupted at OS call {k} of {total}"
        assert Dataset.open(root, require_complete=True).load().index.tolist() == list(range(7))
    assert flush_steps >= 3  # the case that used to make a dataset impossible to resume was exercised


def test_resume_cleans_temporary_files_and_an_unnamed_chunk(tmp_path):
    root = tmp_path / "ds"
    _collect(root)
    want = _tree(root)
    (root / ".manifest.json.abc.tmp").write_bytes(b"half")
    (root / "journal" / ".s_00000009.npz.x.tmp").write_bytes(b"half")
    (root / "chunk_00007.npz").write_bytes(b"not named by the manifest")
    DatasetWriter.open(root)
    assert _tree(root) == want


def test_the_manifest_count_must_match_its_chunks(tmp_path):
    root = tmp_path / "ds"
    _collect(root)
    m = json.loads((root / "manifest.json").read_text())
    m["count"] += 1
    (root / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(CorruptStateError, match="count is 8 but the chunks hold 7"):
        Dataset.open(root)


@pytest.mark.parametrize("where", ["../other/chunk_00000.npz", "ABS", "fifo", "dir", "link"])
def test_a_manifest_cannot_point_a_reader_elsewhere(tmp_path, where):
    other, root = tmp_path / "other", tmp_path / "ds"
    _collect(other)
    _collect(root)
    m = json.loads((root / "manifest.json").read_text())
    target = {"ABS": str(other / "chunk_00000.npz"), "link": "link"}.get(where, where)
    if where == "fifo":
        os.mkfifo(root / "fifo")
    elif where == "dir":
        (root / "dir").mkdir()
    elif where == "link":
        (root / "link").symlink_to(other / "chunk_00000.npz")
    m["chunks"][0]["file"] = target
    m["chunks"][0]["sha256"] = json.loads((other / "manifest.json").read_text())["chunks"][0]["sha256"]
    (root / "manifest.json").write_text(json.dumps(m))
    for read in (lambda: Dataset.open(root), lambda: DatasetWriter.open(root)):
        with pytest.raises(UnsafeFileError):
            _no_hang(read)
    with pytest.raises(UnsafeFileError):
        _no_hang(lambda: Dataset(root, Dataset.open(root, verify=False).manifest).load())


def _old_style_dataset(root: Path) -> None:
    """A dataset as the code before this change wrote it: ``np.savez`` chunks (zip timestamps of the
    time of writing), the same manifest layout."""
    import hashlib

    root.mkdir()
    (root / "journal").mkdir()
    n = 5
    arrays = {
        "rgb": np.stack([_frame(i).rgb for i in range(n)]),
        "depth": np.stack([_frame(i).depth for i in range(n)]),
        "label": np.stack([se3.inverse(_N(i)) for i in range(n)]),
        "N": np.stack([_N(i) for i in range(n)]),
        "T_world_eef": np.stack([np.eye(4)] * n),
        "index": np.arange(n, dtype=np.int64),
        "timestamp": np.arange(n, dtype=float),
    }
    np.savez(root / "chunk_00000.npz", **arrays)
    np.savez(
        root / "reference.npz", rgb=_frame(-1).rgb[None], depth=_frame(-1).depth[None], T_world_eef=np.eye(4)[None]
    )
    sha = {f: hashlib.sha256((root / f).read_bytes()).hexdigest() for f in ("chunk_00000.npz", "reference.npz")}
    manifest = {
        "format": "skilladapt-dataset",
        "version": 1,
        "kind": "object",
        "object": "x",
        "modality": "rgbd",
        "resolution": list(RES),
        "R_world_eef": np.eye(4).tolist(),
        "ranges": RANGES.to_json(),
        "fine_ranges": None,
        "seed": 0,
        "chunk_size": 5,
        "target_count": 7,
        "count": n,
        "chunks": [{"file": "chunk_00000.npz", "count": n, "sha256": sha["chunk_00000.npz"]}],
        "reference": {"file": "reference.npz", "sha256": sha["reference.npz"]},
        "complete": False,
        "extra": {},
    }
    (root / "manifest.json").write_text(json.dumps(manifest, indent=2))


def test_a_dataset_written_by_the_old_code_still_opens_and_resumes(tmp_path):
    root = tmp_path / "old"
    _old_style_dataset(root)
    assert len(Dataset.open(root).load()) == 5
    _collect(root)  # resumes at sample 5, with chunk size 5
    s = Dataset.open(root, require_complete=True).load()
    assert s.index.tolist() == list(range(7))
    np.testing.assert_array_equal(s.rgb[6], _frame(6).rgb)


# --------------------------------------------------------------------------------------------
# truncations and corruptions of every kind of file
# --------------------------------------------------------------------------------------------


def _model_dir(root: Path) -> None:
    root.mkdir(parents=True)
    spec = InputSpec("rgb", RES, 16)
    Segmenter(UNet(3, (4, 8)), spec, "object", "x").save(root / pipeline.OBJECT_SEGMENTER)
    net = AlignNet(AlignArch(3, 16, (4, 8), 8, False))
    AlignmentModel(net, spec, RANGES, np.eye(4), "x", "coarse").save(root / pipeline.COARSE)
    pipeline.save_mask(root / pipeline.EEF_REFERENCE_MASK, np.zeros(RES, bool))
    pipeline.save_mask(root / pipeline.OBJECT_REFERENCE_MASK, np.ones(RES, bool))
    bundle = {
        "format": "skilladapt-bundle",
        "version": 1,
        "object": "x",
        "modality": "rgb",
        "R_world_eef": np.eye(4).tolist(),
        "reference_area_px": 10.0,
        "reference_depth_m": None,
        "segmenter": pipeline.OBJECT_SEGMENTER,
        "coarse": pipeline.COARSE,
        "fine": None,
        "servo": {},
        "symmetry": None,
        "complete": True,
    }
    (root / pipeline.BUNDLE).write_text(json.dumps(bundle))
    (root / pipeline.CONFIDENCE).write_text(json.dumps({"format": "skilladapt-confidence", "thresholds": {}}))


def _skill_files(root: Path) -> None:
    root.mkdir(parents=True)
    rng = np.random.default_rng(0)
    T = np.stack([se3.exp(rng.normal(size=6) * 0.1) for _ in range(5)])
    save_skill(PoseTrajectory.from_world_poses(T, 0.1), root / "pose.npz")
    save_skill(TwistSequence(rng.normal(size=(5, 6)) * 0.01, 0.1), root / "twist.npz")
    save_skill(DomeSkill(T[0], TwistSequence(rng.normal(size=(4, 6)) * 0.01, 0.1)), root / "dome.npz")


def _partial_dataset(root: Path) -> None:
    """A dataset with one chunk and two journal files (an unfinished collection)."""
    w = DatasetWriter.create(
        root,
        kind="object",
        object_name="x",
        modality="rgbd",
        resolution=RES,
        R_world_eef=np.eye(4),
        ranges=RANGES,
        fine_ranges=None,
        seed=0,
        target_count=9,
        chunk_size=3,
    )
    w.set_reference(_frame(-1), np.eye(4))
    for i in range(5):
        w.append(_frame(i), _N(i), np.eye(4))


def _read_dataset(root: Path) -> None:
    ds = Dataset.open(root)
    ds.load()
    ds.reference_frame()
    DatasetWriter.open(root)


def _read_models(root: Path) -> None:
    pipeline.load_aligner(root)


def _read_checkpoint(root: Path) -> None:
    assert load_checkpoint(root / "f.ckpt") is not None


#: (the kind of file, how to make a directory holding it, the file, how to read it)
FILES: list[tuple[str, Callable[[Path], None], str, Callable[[Path], None]]] = [
    ("dataset manifest", _partial_dataset, "manifest.json", _read_dataset),
    ("dataset chunk", _partial_dataset, "chunk_00000.npz", _read_dataset),
    ("dataset reference", _partial_dataset, "reference.npz", _read_dataset),
    ("journal file", _partial_dataset, "journal/s_00000004.npz", _read_dataset),
    ("bundle", _model_dir, pipeline.BUNDLE, _read_models),
    ("segmenter manifest", _model_dir, "object_segmenter.json", _read_models),
    ("segmenter weights", _model_dir, "object_segmenter.safetensors", _read_models),
    ("alignment manifest", _model_dir, "f.json", _read_models),
    ("alignment weights", _model_dir, "f.safetensors", _read_models),
    ("reference mask", _model_dir, pipeline.OBJECT_REFERENCE_MASK, _read_models),
    ("confidence model", _model_dir, pipeline.CONFIDENCE, _read_models),
    ("checkpoint metadata", lambda r: _checkpoint(r), "f.ckpt.json", _read_checkpoint),
    ("checkpoint tensors", lambda r: _checkpoint(r), "f.ckpt.safetensors", _read_checkpoint),
    ("pose skill", _skill_files, "pose.npz", lambda r: load_skill(r / "pose.npz")),
    ("twist skill", _skill_files, "twist.npz", lambda r: load_skill(r / "twist.npz")),
    ("dome skill", _skill_files, "dome.npz", lambda r: load_skill(r / "dome.npz")),
]


def _checkpoint(root: Path) -> None:
    root.mkdir(parents=True)
    save_checkpoint(root / "f.ckpt", {"w": torch.ones(3), "gen": torch.Generator().get_state()}, {"epoch": 1})


def _truncations(n: int) -> list[int]:
    return sorted({0, 1, 7, n // 3, n // 2, n - 2})


@pytest.mark.parametrize("kind,make,name,read", FILES, ids=[f[0] for f in FILES])
def test_every_truncation_of_every_file_is_a_typed_error(tmp_path, kind, make, name, read):
    make(tmp_path / "base")
    read(tmp_path / "base")  # the intact files read
    size = (tmp_path / "base" / name).stat().st_size
    for cut in _truncations(size):
        d = tmp_path / f"cut{cut}"
        shutil.copytree(tmp_path / "base", d, symlinks=True)
        (d / name).write_bytes((d / name).read_bytes()[:cut])
        with pytest.raises(SkillAdaptError):
            _no_hang(lambda d=d: read(d))


@pytest.mark.parametrize("kind,make,name,read", FILES, ids=[f[0] for f in FILES])
def test_corrupted_bytes_directories_and_fifos_are_typed_errors(tmp_path, kind, make, name, read):
    """A flipped byte anywhere either still reads (it hit a value: the file is not malformed) or is a
    typed error; a directory or a FIFO in the file's place is refused without blocking."""
    make(tmp_path / "base")
    data = (tmp_path / "base" / name).read_bytes()
    positions = sorted({0, 1, len(data) // 4, len(data) // 2, 3 * len(data) // 4, len(data) - 30, len(data) - 1})
    refused = 0
    for pos in positions:
        d = tmp_path / f"flip{pos}"
        shutil.copytree(tmp_path / "base", d, symlinks=True)
        b = bytearray(data)
        b[pos] ^= 0xFF
        (d / name).write_bytes(bytes(b))
        try:
            _no_hang(lambda d=d: read(d))
        except SkillAdaptError:
            refused += 1
    assert refused >= 1
    for replacement in ("dir", "fifo"):
        d = tmp_path / replacement
        shutil.copytree(tmp_path / "base", d, symlinks=True)
        (d / name).unlink()
        os.mkdir(d / name) if replacement == "dir" else os.mkfifo(d / name)
        with pytest.raises(SkillAdaptError):
            _no_hang(lambda d=d: read(d))


@pytest.mark.parametrize(
    "arrays,match",
    [
        ({}, "header"),
        ({"header": np.array("not json")}, "Expecting value"),
        ({"header": np.array("[1]")}, "JSON object"),
        ({"header": np.array(json.dumps({"kind": "other", "dt": 0.1}))}, "unknown skill kind"),
        ({"header": np.array(json.dumps({"kind": "twist_sequence", "dt": "0.1"}))}, "dt must be a number"),
        ({"header": np.array(json.dumps({"kind": "twist_sequence", "dt": 0.1}))}, "lacks its array"),
        (
            {"header": np.array(json.dumps({"kind": "twist_sequence", "dt": 0.1})), "twists_eef": np.zeros((3, 5))},
            r"expected real numbers of shape \(N, 6\)",
        ),
        (
            {
                "header": np.array(json.dumps({"kind": "twist_sequence", "dt": 0.1})),
                "twists_eef": np.zeros((3, 6), complex),
            },
            "complex",
        ),
        (
            {
                "header": np.array(json.dumps({"kind": "dome", "dt": 0.1})),
                "T_world_bottleneck": np.ones((4, 4)),
                "twists_eef": np.zeros((3, 6)),
            },
            "T_world_bottleneck",
        ),
        (
            {"header": np.array(json.dumps({"kind": "twist_sequence", "dt": -1.0})), "twists_eef": np.zeros((3, 6))},
            "dt",
        ),
    ],
)
def test_malformed_skill_contents_are_typed_errors(tmp_path, arrays, match):
    p = tmp_path / "s.npz"
    np.savez(p, **arrays)
    with pytest.raises(CorruptStateError, match=match):
        load_skill(p)


def test_a_skill_file_holding_a_pickle_is_refused_unread(tmp_path):
    p = tmp_path / "s.npz"
    np.savez(p, header=np.array(json.dumps({"kind": "twist_sequence", "dt": 0.1})), twists_eef=np.array([{}], object))
    with pytest.raises(CorruptStateError, match="pickle"):
        load_skill(p)
    np.save(tmp_path / "one.npy", np.zeros(3))
    with pytest.raises(CorruptStateError):
        load_skill(tmp_path / "one.npy")


@pytest.mark.parametrize(
    "field,value", [("segmenter", "../elsewhere/object_segmenter"), ("coarse", "/tmp/f"), ("coarse", 3)]
)
def test_a_bundle_cannot_name_models_outside_its_directory(tmp_path, field, value):
    other, root = tmp_path / "elsewhere", tmp_path / "models"
    _model_dir(other)
    _model_dir(root)
    b = json.loads((root / pipeline.BUNDLE).read_text())
    b[field] = value
    (root / pipeline.BUNDLE).write_text(json.dumps(b))
    with pytest.raises(CorruptStateError):
        pipeline.load_aligner(root)


def test_model_weights_outside_the_manifest_directory_are_refused(tmp_path):
    other, root = tmp_path / "elsewhere", tmp_path / "models"
    _model_dir(other)
    _model_dir(root)
    m = json.loads((root / "f.json").read_text())
    m["weights"]["file"] = "../elsewhere/f.safetensors"
    (root / "f.json").write_text(json.dumps(m))
    with pytest.raises(UnsafeFileError, match=r"outside|'\.\.'"):
        AlignmentModel.load(root / "f")


def test_checkpoints_hold_no_pickle_and_round_trip(tmp_path):
    g = torch.Generator().manual_seed(3)
    state = g.get_state()
    path = save_checkpoint(tmp_path / "f.ckpt", {"w": torch.arange(4.0), "gen": state}, {"step": 5, "big": 2**100})
    tensors_file, meta_file = checkpoint_files(tmp_path / "f.ckpt")
    assert path == meta_file and tensors_file.read_bytes()[:8] != b"\x80\x04\x95"[:8]
    ck = load_checkpoint(tmp_path / "f.ckpt")
    assert ck is not None
    tensors, meta = ck
    assert meta == {"step": 5, "big": 2**100} and torch.equal(tensors["gen"], state)
    assert load_checkpoint(tmp_path / "none") is None


@pytest.mark.parametrize("key", ["reference_area_px", "reference_depth_m"])
def test_reference_numbers_in_a_bundle_must_be_finite_numbers(tmp_path, key):
    root = tmp_path / "models"
    _model_dir(root)
    b = json.loads((root / pipeline.BUNDLE).read_text())
    for bad in ("12", float("inf"), [1.0], True):
        (root / pipeline.BUNDLE).write_text(json.dumps(b | {key: bad}))
        with pytest.raises(CorruptStateError, match=key):
            pipeline.load_aligner(root)


@pytest.mark.parametrize("servo", [{"gain": "0.6"}, {"gain": float("nan")}, {"converge_steps": 2.5}, [1], {"final": 3}])
def test_malformed_servo_settings_in_a_bundle_are_typed_errors(tmp_path, servo):
    root = tmp_path / "models"
    _model_dir(root)
    b = json.loads((root / pipeline.BUNDLE).read_text())
    (root / pipeline.BUNDLE).write_text(json.dumps(b | {"servo": servo}))
    with pytest.raises(CorruptStateError, match="servo"):
        pipeline.load_aligner(root)
    (root / pipeline.BUNDLE).write_text(json.dumps(b | {"servo": {"gain": 1, "unknown_key": "kept out"}}))
    assert pipeline.load_aligner(root).config.gain == 1.0


def test_a_journal_that_leads_outside_the_dataset_is_refused(tmp_path):
    root, elsewhere = tmp_path / "ds", tmp_path / "elsewhere"
    _partial_dataset(root)
    shutil.move(root / "journal", elsewhere)
    (root / "journal").symlink_to(elsewhere)
    with pytest.raises(UnsafeFileError, match="symlink"):
        DatasetWriter.open(root)
    assert sorted(p.name for p in elsewhere.iterdir()) == ["s_00000003.npz", "s_00000004.npz"]  # untouched


def test_a_checkpoint_save_interrupted_between_tensors_and_json_keeps_the_one_before(tmp_path, monkeypatch):
    import torch

    import skilladapt.learning.checkpoint as ckpt

    stem = tmp_path / "f.ckpt"
    save_checkpoint(stem, {"w": torch.ones(3)}, {"epoch": 1})

    def crash(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(ckpt, "atomic_write_json", crash)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(stem, {"w": torch.full((3,), 2.0)}, {"epoch": 2})
    monkeypatch.undo()
    tensors, meta = load_checkpoint(stem)
    assert meta == {"epoch": 1} and torch.equal(tensors["w"], torch.ones(3))
    save_checkpoint(stem, {"w": torch.full((3,), 3.0)}, {"epoch": 3})  # the next save completes and tidies up
    assert load_checkpoint(stem)[1] == {"epoch": 3}
    assert not (tmp_path / "f.ckpt.safetensors.prev").exists()


def test_a_compressed_npz_that_would_unpack_without_bound_is_refused():
    """A zip bomb: 64 MB of zeros in a ~64 kB archive is refused before anything is unpacked."""
    import io as _io

    import numpy as np

    from skilladapt.errors import UnsafeFileError
    from skilladapt.io import parse_npz

    buf = _io.BytesIO()
    np.savez_compressed(buf, a=np.zeros(64 << 20, np.uint8))
    with pytest.raises(UnsafeFileError, match="unpack"):
        parse_npz(buf.getvalue(), "a skill")
    small = _io.BytesIO()
    np.savez_compressed(small, a=np.arange(1000.0))
    np.testing.assert_array_equal(parse_npz(small.getvalue(), "a skill")["a"], np.arange(1000.0))
