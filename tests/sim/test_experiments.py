"""The experiments package: protocol (a)'s lying kinematics (true C = M⁻¹), the trial cache, and a tiny
quick run of each experiment end to end (oracle, none, icp; one object / task; 2 trials), resumed."""

from __future__ import annotations

import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.geometry import se3
from skilladapt.geometry.metrics import pose_errors
from skilladapt.sim.experiments.methods import DisplacedRobot, check_methods, method_label
from skilladapt.sim.experiments.runner import ResultStore, TrialSpec

# ------------------------------------------------------------------------------ pure algebra


class _KinematicRobot:
    """A perfect kinematic robot holding an object at ``T_eef_obj`` (no simulator)."""

    control_dt = 0.02

    def __init__(self, T_eef_obj: np.ndarray) -> None:
        self.T = se3.identity()
        self.G = T_eef_obj
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def eef_pose(self) -> np.ndarray:
        return self.T.copy()

    def move_eef_to(self, T: np.ndarray, *, max_duration_s: float | None = None) -> None:
        self.T = np.asarray(T, float).copy()
        self.t += 0.1

    def servo_eef(self, T: np.ndarray) -> None:
        self.move_eef_to(T)

    def object_pose(self) -> np.ndarray:
        return self.T @ self.G


def _rand(rng: np.random.Generator, t: float = 0.05, r: float = 0.5) -> np.ndarray:
    return se3.random_uniform_box(rng, t, r)


def test_displaced_robot_shows_the_grasp_M_S():
    """An observer trusting the reported pose T sees the object at T · (M · S): the emulated grasp is M · S."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        S, M, T = _rand(rng), _rand(rng), _rand(rng, 0.5, 2.0)
        inner = _KinematicRobot(S)
        bot = DisplacedRobot(inner, M)
        bot.move_eef_to(T)
        np.testing.assert_allclose(bot.eef_pose(), T, atol=1e-12)
        np.testing.assert_allclose(inner.eef_pose(), T @ M, atol=1e-12)  # truly displaced by M
        np.testing.assert_allclose(inner.object_pose(), bot.eef_pose() @ (M @ S), atol=1e-12)
        # the corrective transform of skill grasp S to the emulated grasp M·S is M⁻¹
        np.testing.assert_allclose(S @ se3.inverse(M @ S), se3.inverse(M), atol=1e-12)


def test_world_motion_through_the_lie_is_unchanged():
    """A world-frame step W, expressed in the reported EEF frame and commanded, moves the true EEF by W
    (so the calibrated baselines servo correctly under protocol (a))."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        M, T0, W = _rand(rng), _rand(rng, 0.5, 2.0), _rand(rng, 0.1, 0.5)
        inner = _KinematicRobot(se3.identity())
        bot = DisplacedRobot(inner, M)
        bot.move_eef_to(T0)
        T_true_before = inner.eef_pose()
        T_rep = bot.eef_pose()
        V = se3.inverse(T_rep) @ W @ T_rep
        bot.move_eef_to(T_rep @ V)
        np.testing.assert_allclose(inner.eef_pose(), W @ T_true_before, atol=1e-10)


def test_oracle_under_the_lie_gives_M_inverse(monkeypatch):
    """The adapter with the apparent-grasp oracle: skill grasp aligned honestly, then M set: C = M⁻¹."""
    import skilladapt.sim.experiments.methods as methods
    from skilladapt.sim.grasp import get_grasp

    class _World:  # stands in for the world; the oracle reads its true grasp through get_grasp
        def __init__(self, G: np.ndarray) -> None:
            self.G = G

    monkeypatch.setattr("skilladapt.sim.grasp.get_grasp", lambda w: w.G if isinstance(w, _World) else get_grasp(w))
    rng = np.random.default_rng(2)
    for _ in range(10):
        S, M = _rand(rng), _rand(rng)
        world = _World(S)
        bot = DisplacedRobot(_KinematicRobot(S))
        ad = GraspAdapter({"obj": methods.ApparentOracleAligner(world)})
        ad.record_skill_grasp("s", "obj", bot, None)  # type: ignore[arg-type]
        bot.M = M
        ad.deploy("obj", bot, None)  # type: ignore[arg-type]
        C = ad.correction("s").C_eef
        np.testing.assert_allclose(C, se3.inverse(M), atol=1e-10)
        assert pose_errors(C, se3.inverse(M)).translation_mm[0] < 1e-6


def test_method_names_and_labels():
    assert check_methods(["icp", "oracle", "icp"]) == ["icp", "oracle"]
    with pytest.raises(Exception, match="unknown method"):
        check_methods(["dino"])
    assert method_label("icp", "oracle") == "icp@oracle_masks"
    assert method_label("rgb", "oracle") == "rgb"
    assert method_label("icp", "learned") == "icp"


def test_result_store_resumes_past_a_torn_line(tmp_path):
    p = tmp_path / "trials.jsonl"
    s = ResultStore(p)
    s.append({"key": "a", "x": np.float64(1.0), "m": np.eye(2)})
    s.append({"key": "b", "x": 2})
    with p.open("a") as fh:
        fh.write('{"key": "c", "x"')  # killed mid-write
    s2 = ResultStore(p)
    assert set(s2.records) == {"a", "b"} and s2.records["a"]["m"] == [[1.0, 0.0], [0.0, 1.0]]
    s2.append({"key": "c", "x": 3})
    assert set(ResultStore(p).records) == {"a", "b", "c"}


def _count_trial(spec):
    return {"ran": True}


def test_rerun_stale_reruns_only_records_of_other_code(tmp_path):
    from skilladapt.sim.experiments.runner import code_fingerprint, run_trials

    specs = [TrialSpec("peg", "replay", "peg_2mm", "none", "none", 0, (i,)) for i in range(3)]
    store = ResultStore(tmp_path / "trials.jsonl")
    store.append({"key": specs[0].key, "code": code_fingerprint(), "ran": False})
    store.append({"key": specs[1].key, "code": "an-old-version", "ran": False})
    recs = run_trials(specs, _count_trial, store, workers=1, progress=False)
    assert [r["ran"] for r in recs] == [False, False, True]  # cached records are reused as they are
    recs = run_trials(specs, _count_trial, store, workers=1, progress=False, rerun_stale=True)
    assert [r["ran"] for r in recs] == [False, True, True]  # only the other code's record reran
    assert all(r["code"] == code_fingerprint() for r in ResultStore(tmp_path / "trials.jsonl").records.values())


def test_trial_seeds_are_stable_and_method_independent():
    a = TrialSpec("accuracy", "emulated", "hammer", "icp", "icp", 0, (1, 2))
    b = TrialSpec("accuracy", "regrasp", "hammer", "oracle", "oracle", 0, (1, 2))
    assert a.base_seed("skill", 1) == b.base_seed("skill", 1)  # same grasps for every method and protocol
    assert a.rng_seed("camera") != b.rng_seed("camera")
    assert a.key != b.key and a.key.startswith("v")
    assert TrialSpec("accuracy", "emulated", "hammer", "icp", "icp", 1, (1, 2)).base_seed("skill", 1) != a.base_seed(
        "skill", 1)


# ------------------------------------------------------------------------------ simulator


def test_displaced_sim_robot_matches_the_emulated_grasp():
    """In the simulator: with the lie M the object's true pose equals reported EEF · M · S."""
    from skilladapt.sim import SimRobot, build_world
    from skilladapt.sim.objects import get_object
    from skilladapt.sim.scene import RobotRealism

    with build_world(obj=get_object("hammer")) as world:
        robot = SimRobot(world, realism=RobotRealism.off())  # exact kinematics: the algebra alone
        S = world.T_eef_obj_current
        M = se3.from_xyz_rotvec([0.02, -0.005, 0.01, 0.1, -0.2, 0.05])
        bot = DisplacedRobot(robot, M)
        bot.teleport_eef_to(world.T_world_ref)
        np.testing.assert_allclose(bot.eef_pose(), world.T_world_ref, atol=1e-4)
        np.testing.assert_allclose(world.object_pose(), bot.eef_pose() @ M @ S, atol=1e-9)
        # the default (uncalibrated) arm: the same up to its calibration error (~1 mm at this pose)
        bot = DisplacedRobot(SimRobot(world), M)
        bot.teleport_eef_to(world.T_world_ref)
        off = se3.inverse(bot.eef_pose() @ M @ S) @ world.object_pose()
        assert np.linalg.norm(off[:3, 3]) < 2e-3 and np.degrees(se3.geodesic_angle(off)) < 0.2


def _read(path):
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.mark.slow
def test_quick_accuracy_run_end_to_end_and_resume(tmp_path, capsys):
    from skilladapt.sim.experiments.cli import main

    argv = ["accuracy", "--methods", "oracle", "none", "icp", "--objects", "hammer", "--trials", "2", "--quick",
            "--oracle-masks", "--out", str(tmp_path), "--no-progress", "--workers", "2"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    d = tmp_path / "accuracy"
    for f in ("trials.jsonl", "summary.json", "summary.csv", "table.md", "accuracy_emulated.png",
              "accuracy_regrasp.png"):
        assert (d / f).exists(), f
    recs = _read(d / "trials.jsonl")
    assert len(recs) == 2 * 3 * 2  # protocols × methods × trials
    summ = json.loads((d / "summary.json").read_text())["summary"]
    for proto in ("emulated", "regrasp"):
        row = summ[proto]["hammer"]
        assert row["oracle"]["translation_norm_mm_mean"] < 1e-6
        assert row["none"]["translation_norm_mm_mean"] > 1.0  # the grasps did change
        assert row["icp@oracle_masks"]["translation_norm_mm_mean"] < row["none"]["translation_norm_mm_mean"]
    for r in recs:
        if r["protocol"] == "emulated":  # protocol (a): the true C is M⁻¹
            np.testing.assert_allclose(r["C_true"], se3.inverse(np.array(r["M"])), atol=1e-9)
    assert "icp@oracle_masks" in out and "| **average** |" in out

    # a finished run re-renders from the cache without simulating
    assert main(argv) == 0
    assert "(0 run now" in capsys.readouterr().out
    # an interrupted run (a torn last line, two trials missing) resumes and runs only what is missing
    lines = (d / "trials.jsonl").read_text().splitlines()
    (d / "trials.jsonl").write_text("\n".join(lines[:-2]) + "\n" + lines[-2][:20])
    assert main(argv) == 0
    assert "(2 run now" in capsys.readouterr().out
    again = ResultStore(d / "trials.jsonl").records  # the torn line stays in the file and is skipped
    assert len(again) == len(recs)
    for r in recs:  # deterministic: the rerun trials reproduce the originals
        np.testing.assert_allclose(again[r["key"]]["C_est"], r["C_est"], atol=1e-6)


@pytest.mark.slow
def test_quick_task_run_end_to_end(tmp_path, capsys):
    from skilladapt.sim.experiments.cli import main

    argv = ["tasks", "--methods", "oracle", "none", "icp", "--tasks", "hammer", "--trials", "2", "--oracle-masks",
            "--out", str(tmp_path), "--no-progress", "--workers", "1"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    d = tmp_path / "tasks"
    assert (d / "tasks.png").exists() and (d / "summary.csv").exists()
    summ = json.loads((d / "summary.json").read_text())["summary"]["hammer"]
    assert summ["oracle"]["success_rate"] == 1.0
    assert summ["oracle"]["n"] == 2 and summ["none"]["n"] == 2 and summ["icp@oracle_masks"]["n"] == 2
    assert "targets (paper)" in out
    assert main(argv) == 0
    assert "(0 run now" in capsys.readouterr().out


def test_a_declared_grasp_family_reaches_every_method_and_labels_the_rows(tmp_path, capsys):
    from types import SimpleNamespace

    from skilladapt.geometry.grasp_family import PlanarGrasps
    from skilladapt.sim.experiments.cli import main
    from skilladapt.sim.experiments.common import declared_grasp_families

    argv = ["tasks", "--methods", "icp", "oracle", "--tasks", "hammer", "--trials", "1", "--oracle-masks",
            "--grasp-family", "planar", "--out", str(tmp_path), "--no-progress", "--workers", "1"]
    assert main(argv) == 0
    d = tmp_path / "tasks"
    summary = json.loads((d / "summary.json").read_text())
    assert "--grasp-family planar" in summary["command"]  # the recorded command reproduces the run
    assert summary["grasp_family"] == "planar" and set(summary["summary"]["hammer"]) == {
        "icp@oracle_masks+planar", "oracle+planar"}
    recs = [json.loads(line) for line in (d / "trials.jsonl").read_text().splitlines()]
    fam = PlanarGrasps("y")
    for r in recs:  # ICP's C too: the family is the gripper's, every method's alignments are projected
        assert fam.deviation(np.asarray(r["C_est"]))[0] < 1e-9 and fam.deviation(np.asarray(r["C_est"]))[1] < 1e-6
        assert not r["aligned"] or r["deploy_info"]["grasp_family"].startswith("planar")
    spec = TrialSpec("tasks", "replay", "glass", "icp", "icp", 0, (0,), {"grasp_family": "planar"})
    glass = SimpleNamespace(obj=SimpleNamespace(name="glass", round_handle=None, symmetry_axis=np.array([1.0, 0, 0])))
    hammer = SimpleNamespace(obj=SimpleNamespace(name="hammer", round_handle=None, symmetry_axis=None))
    rolling = SimpleNamespace(obj=SimpleNamespace(name="file", round_handle=True, symmetry_axis=None))
    # the glass's grasps roll it about its stem, its symmetry axis: in the family up to the symmetry
    # the user declares (3° off the truth)
    from skilladapt.sim.learning import object_symmetry

    assert declared_grasp_families(spec, glass) == {"glass": PlanarGrasps("y", symmetry=object_symmetry("glass"))}
    assert declared_grasp_families(spec, rolling) == {"file": None}  # a visible roll: none declared
    assert declared_grasp_families(spec, hammer) == {"hammer": fam}
    # nothing declared: explicitly none, so a family declared with the learned models reaches no method
    plain = TrialSpec("tasks", "replay", "hammer", "icp", "icp", 0, (0,))
    assert declared_grasp_families(plain, hammer) == {"hammer": None}


def test_register_adds_the_three_commands():
    import argparse

    from skilladapt.sim.experiments.cli import register

    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd")
    register(sub)
    for name in ("accuracy", "peg", "tasks"):
        a = ap.parse_args([name, "--methods", "oracle", "--trials", "3"])
        assert a.experiment == name and a.trials == 3 and callable(a.func)


def test_a_bad_provider_fails_clearly(tmp_path, capsys):
    from skilladapt.sim.experiments.cli import main

    assert main(["peg", "--methods", "rgb", "--tasks", "peg_8mm", "--trials", "1", "--out", str(tmp_path),
                 "--provider", "no_such_module:provider", "--no-progress"]) == 2
    assert "MODULE:FUNC" in capsys.readouterr().err


def test_a_provider_with_a_preset_is_refused(tmp_path, capsys):
    """A provider picks its own models; a --preset beside it would label the rows with models they
    did not use (it labelled a default set's trials rgb@cascade)."""
    from skilladapt.sim.experiments.cli import main

    assert main(["tasks", "--methods", "rgb", "--tasks", "bread", "--trials", "1", "--out", str(tmp_path),
                 "--preset", "cascade", "--provider", f"{__name__}:fake_provider", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--preset cascade" in err and "pass one of the two" in err
    assert not (tmp_path / "tasks" / "trials.jsonl").exists()


def fake_provider(object_name: str, modality: str):
    """A model provider standing in for skilladapt.sim.learning: C = I and a box mask around the image centre."""
    from skilladapt.adaptation.aligner import FixedAligner

    def segment(frame):
        h, w = frame.shape
        m = np.zeros((h, w), bool)
        m[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4] = True
        return m

    return FixedAligner(se3.identity()), segment


def test_learned_rows_come_from_the_provider(tmp_path, capsys):
    """The learned methods and the baselines' segmentation come from the provider (no oracle masks)."""
    from skilladapt.sim.experiments.cli import main

    assert main(["accuracy", "--methods", "rgb", "none", "icp", "--objects", "hammer", "--protocols", "emulated",
                 "--trials", "1", "--provider", f"{__name__}:fake_provider", "--out", str(tmp_path),
                 "--no-progress", "--no-plot", "--workers", "1"]) == 0
    summ = json.loads((tmp_path / "accuracy" / "summary.json").read_text())
    row = summ["summary"]["emulated"]["hammer"]
    assert set(row) == {"rgb", "none", "icp"} and summ["mask_source"] == "learned"
    assert row["rgb"]["translation_norm_mm_mean"] == pytest.approx(row["none"]["translation_norm_mm_mean"])
    assert "oracle masks" not in capsys.readouterr().out


def test_split_selects_disjoint_trials_and_is_recorded(tmp_path, capsys):
    """--split tune and --split test draw other grasps; the machine-readable table says which split it is."""
    from skilladapt.sim import splits
    from skilladapt.sim.experiments.cli import main

    base = ["accuracy", "--methods", "none", "--objects", "hammer", "--protocols", "emulated", "--trials", "1",
            "--no-progress", "--no-plot", "--workers", "1"]
    runs = {}
    for split in ("tune", "test"):
        out = tmp_path / split
        assert main([*base, "--split", split, "--out", str(out), "--publish", str(out / "pub")]) == 0
        res = json.loads((out / "accuracy" / "results.json").read_text())
        assert res == json.loads((out / "pub" / "accuracy.json").read_text())
        assert res["split"] == split and res["run_seed"] == splits.split_seed(split, 0)
        assert res["rows"] and res["code"] and res["date"]
        runs[split] = _read(out / "accuracy" / "trials.jsonl")
    assert runs["tune"][0]["key"] != runs["test"][0]["key"]
    assert not np.allclose(runs["tune"][0]["C_true"], runs["test"][0]["C_true"])
    capsys.readouterr()


def test_trials_deploy_under_other_lighting_than_the_collection():
    """Every trial lights its world with a draw other than the collection's, the same for every method."""
    from skilladapt.sim.experiments.common import deploy_lighting
    from skilladapt.sim.scene import SceneConfig, build_world

    a = TrialSpec("accuracy", "emulated", "hammer", "rgb", "rgb", 1_000_000, (0, 1))
    b = TrialSpec("accuracy", "regrasp", "hammer", "icp", "icp", 1_000_000, (0, 1))
    c = TrialSpec("accuracy", "emulated", "hammer", "rgb", "rgb", 1_000_000, (1, 1))
    assert a.lighting_seed() == b.lighting_seed() != c.lighting_seed()
    with build_world(SceneConfig()) as world:
        before = world.model.light_diffuse.copy(), world.model.light_dir.copy()
        deploy_lighting(world, a)
        after = world.model.light_diffuse.copy(), world.model.light_dir.copy()
        assert not (np.allclose(before[0], after[0]) and np.allclose(before[1], after[1]))
        deploy_lighting(world, b)
        np.testing.assert_array_equal(world.model.light_diffuse, after[0])


def test_bench_scores_a_users_tool_under_a_users_scene_in_worker_processes(tmp_path, capsys):
    """--objects tool.toml and --scene scene.toml reach the spawned workers; rows say which rig they are."""
    from skilladapt.sim.experiments.cli import main

    rigs = Path(__file__).resolve().parents[2] / "examples" / "rigs"
    argv = ["accuracy", "--methods", "none", "oracle", "--objects", str(rigs / "mallet.toml"), "--protocols",
            "regrasp", "--trials", "2", "--scene", str(rigs / "camera_left.toml"), "--out", str(tmp_path),
            "--no-progress", "--no-plot", "--workers", "2"]
    assert main(argv) == 0
    summ = json.loads((tmp_path / "accuracy" / "summary.json").read_text())["summary"]["regrasp"]["mallet"]
    labels = sorted(summ)
    assert len(labels) == 2 and all("@scene-" in lab for lab in labels)
    oracle = next(v for k, v in summ.items() if k.startswith("oracle"))
    assert oracle["translation_norm_mm_mean"] < 1e-6
    capsys.readouterr()


def test_bench_deploys_under_the_deploy_scene_with_the_collection_scenes_models(tmp_path, monkeypatch, capsys):
    """--deploy-scene builds the trials' worlds; the models still come from --scene; rows say both."""
    from skilladapt.sim.experiments import accuracy, cli
    from skilladapt.sim.scene import RobotRealism

    rigs = Path(__file__).resolve().parents[2] / "examples" / "rigs"
    deploy = tmp_path / "perfect_arm.toml"
    deploy.write_text("[robot]\ncalibration = false\nencoder_noise = false\n")
    provider_scenes, world_scenes = [], []

    def fake_provider(preset, root, scene, device):
        provider_scenes.append(scene)
        return None

    real_world = accuracy._world

    def recording_world(obj_name, scene):
        world_scenes.append(scene)
        return real_world(obj_name, scene)

    monkeypatch.setattr(cli, "make_provider", fake_provider)
    monkeypatch.setattr(accuracy, "_world", recording_world)
    argv = ["accuracy", "--methods", "none", "oracle", "--objects", "hammer", "--protocols", "regrasp",
            "--trials", "1", "--scene", str(rigs / "camera_left.toml"), "--deploy-scene", str(deploy),
            "--out", str(tmp_path), "--no-progress", "--no-plot", "--workers", "1", "--oracle-masks"]
    assert cli.main(argv) == 0
    assert provider_scenes == []  # none / oracle with oracle masks need no models
    assert world_scenes and all(s.robot == RobotRealism(calibration=False, encoder_noise=False) for s in world_scenes)
    assert all(s.camera.pos == (0.467, -0.530, 0.955) for s in world_scenes)  # the deploy scene's own camera
    summ = json.loads((tmp_path / "accuracy" / "summary.json").read_text())["summary"]["regrasp"]["hammer"]
    assert len(summ) == 2 and all("@scene-" in lab and "@deploy-" in lab for lab in summ)
    # with learned methods, the provider is made for the collection's scene, not the deployment's
    captured = {}

    def capture_provider(preset, root, scene, device):
        captured["scene"] = scene
        raise SystemExit(0)  # stop before any model is trained

    monkeypatch.setattr(cli, "make_provider", capture_provider)
    with pytest.raises(SystemExit):
        cli.main([*argv[:2], "rgb", *argv[3:]])
    assert captured["scene"].camera.pos == (0.467, 0.530, 0.955)  # camera_left.toml
    capsys.readouterr()


def test_a_deployment_variant_draws_the_noise_of_the_run_it_varies(tmp_path, capsys):
    """Deployed in the scene the models were collected in (an empty --deploy-scene: the default rig),
    a run gives the records of the run without --deploy-scene: same grasps, light and sensor noise."""
    from skilladapt.sim.experiments.cli import main

    same = tmp_path / "default.toml"
    same.write_text("# the default rig\n")
    base = ["accuracy", "--methods", "icp", "--objects", "hammer", "--protocols", "regrasp", "--trials", "1",
            "--oracle-masks", "--no-progress", "--no-plot", "--workers", "1"]
    assert main([*base, "--out", str(tmp_path / "a")]) == 0
    assert main([*base, "--out", str(tmp_path / "b"), "--deploy-scene", str(same)]) == 0
    (a,), (b,) = (_read(tmp_path / run / "accuracy" / "trials.jsonl") for run in ("a", "b"))
    assert "@deploy-" in b["label"] and "@deploy-" not in a["label"]
    np.testing.assert_allclose(np.asarray(a["C_est"]), np.asarray(b["C_est"]), atol=1e-9)  # the same draws
    capsys.readouterr()


def _without_wall_times(rec):
    return {k: v for k, v in rec.items() if "wall" not in k}


@pytest.mark.slow
def test_same_seed_same_records_whatever_the_worker_count(tmp_path, capsys):
    """Same seed, same code, same machine: the same records, in-process or in two workers (wall-clock
    timings aside)."""
    from skilladapt.sim.experiments.cli import main

    base = ["accuracy", "--methods", "oracle", "none", "icp", "--objects", "hammer", "--protocols", "regrasp",
            "--trials", "3", "--oracle-masks", "--no-progress", "--no-plot", "--split", "tune", "--seed", "5"]
    runs = []
    for workers in ("1", "2"):
        out = tmp_path / workers
        assert main([*base, "--out", str(out), "--workers", workers]) == 0
        runs.append({r["key"]: _without_wall_times(r) for r in _read(out / "accuracy" / "trials.jsonl")})
    assert runs[0].keys() == runs[1].keys() and len(runs[0]) == 9
    for key, rec in runs[0].items():
        _assert_same(rec, runs[1][key], key)
    capsys.readouterr()


def _assert_same(a, b, where):
    """Equal records: every string, integer, flag and shape exactly, every float to 1e-9 (numpy's and
    Open3D's reductions may differ in the last bit with memory alignment: measured up to 3e-15 in C)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert isinstance(b, (float, int)) and np.isclose(a, b, rtol=1e-9, atol=1e-9, equal_nan=True), where
    else:
        assert a == b, where


def test_trial_records_keep_the_confidence_signals_and_flags_but_not_the_bulk():
    from skilladapt.sim.experiments.common import _small_info

    info = {
        "aligner": "visual-servo",
        "iterations": 9,
        "history": [{"t": 0.0}],
        "X_pose": [[1.0]],
        "signals": {"area_dev": 0.12, "ref_mask_miss": 0.05},
        "flags": ["area_dev"],
        "other": {"nested": 1.0},
    }
    kept = _small_info(info)
    assert kept == {
        "aligner": "visual-servo",
        "iterations": 9,
        "signals": {"area_dev": 0.12, "ref_mask_miss": 0.05},
        "flags": ["area_dev"],
    }
    json.dumps(kept)  # a trial record is JSON
