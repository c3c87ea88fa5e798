"""GraspAdapter: alignments per skill and per deployment, rewriting, decorator, persistence, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from mock_rig import BlankCamera, KinematicRobot, TrueGraspAligner
from strategies import rigid, trajectories

from skilladapt.adaptation.adapter import GraspAdapter
from skilladapt.adaptation.aligner import Alignment, FixedAligner
from skilladapt.adaptation.skills import PoseTrajectory
from skilladapt.errors import (
    CorruptStateError,
    InvalidInputError,
    InvalidTransformError,
    LowConfidenceError,
    NoSkillGraspError,
    ShapeError,
    SkillAdaptError,
    UnknownObjectError,
)
from skilladapt.geometry import se3
from skilladapt.geometry.correction import corrective_from_grasps
from skilladapt.integrations.policy import grasp_adapted

#: this file's hypothesis settings, applied per test (a loaded profile would be global to the run)
SETTINGS = settings(max_examples=60, deadline=None)


@pytest.fixture
def rng() -> np.random.Generator:
    """A generator of the test's own (same seed for every test): no draw depends on which tests ran first."""
    return np.random.default_rng(7)


R_REF = se3.exp(np.array([0.01, 0.0, 0.02, 0.1, 0.0, 0.2]))


def _setup(S, D):
    aligner = TrueGraspAligner(R_REF)
    adapter = GraspAdapter({"hammer": aligner})
    robot, cam = KinematicRobot(), BlankCamera()
    aligner.grasp = S
    adapter.record_skill_grasp("hammer_nail", "hammer", robot, cam)
    aligner.grasp = D
    adapter.deploy("hammer", robot, cam)
    return adapter, aligner, robot, cam


@SETTINGS
@given(rigid(0.1), rigid(0.1), trajectories())
def test_adapter_rewrites_recorded_skills_exactly(S, D, T_world_eef):
    adapter, *_ = _setup(S, D)
    corr = adapter.correction("hammer_nail")
    np.testing.assert_allclose(corr.C_eef, corrective_from_grasps(S, D), atol=1e-9)
    traj = PoseTrajectory.from_world_poses(T_world_eef, 0.1)
    adapted = adapter.adapt("hammer_nail", traj)
    np.testing.assert_allclose(adapted.world_poses() @ D, traj.world_poses() @ S, atol=1e-9)


def test_skill_grasp_is_aligned_once_and_deployments_recompute_C(rng):
    S, D1, D2 = (se3.exp(rng.normal(size=6) * 0.2) for _ in range(3))
    adapter, aligner, robot, cam = _setup(S, D1)
    assert aligner.calls == 2
    C1 = adapter.correction("hammer_nail")
    aligner.grasp = D2
    adapter.deploy("hammer", robot, cam)
    C2 = adapter.correction("hammer_nail")
    assert aligner.calls == 3  # S was not re-aligned
    assert C2.grasp_id == C1.grasp_id + 1
    np.testing.assert_allclose(C2.C_eef, corrective_from_grasps(S, D2), atol=1e-9)


def test_same_grasp_gives_identity(rng):
    S = se3.exp(rng.normal(size=6) * 0.2)
    adapter, *_ = _setup(S, S)
    np.testing.assert_allclose(adapter.correction("hammer_nail").C_eef, np.eye(4), atol=1e-12)


def test_wrapped_policy_sees_virtual_eef_and_chunks_map(rng):
    S, D = (se3.exp(rng.normal(size=6) * 0.2) for _ in range(2))
    adapter, *_ = _setup(S, D)
    C = adapter.correction("hammer_nail").C_eef
    seen = []

    class Policy:
        def __init__(self):
            self.resets = 0

        def __call__(self, T_world_eef, k):
            seen.append(T_world_eef)
            return np.stack([T_world_eef @ se3.exp(np.r_[0.01 * i, 0, 0, 0, 0, 0]) for i in range(k)])

        def reset(self):
            self.resets += 1

    inner = Policy()
    policy = adapter.wrap_policy(inner, "hammer_nail", command="pose", guard=None)  # the mapping alone
    T_real = se3.exp(rng.normal(size=6))
    chunk = policy(T_real, 4)
    np.testing.assert_allclose(seen[0], T_real @ se3.inverse(C), atol=1e-12)
    assert chunk.shape == (4, 4, 4)
    np.testing.assert_allclose(chunk[0], T_real, atol=1e-12)  # "stay" command maps to the real pose
    # the tool under the chunk's real targets is where the skill grasp would put it
    np.testing.assert_allclose(
        chunk @ D, np.stack([seen[0] @ se3.exp(np.r_[0.01 * i, 0, 0, 0, 0, 0]) for i in range(4)]) @ S, atol=1e-9
    )
    policy.reset()
    assert inner.resets == 1


def test_decorator_forms(rng):
    S, D = (se3.exp(rng.normal(size=6) * 0.2) for _ in range(2))
    adapter, *_ = _setup(S, D)
    C = adapter.correction("hammer_nail").C_eef

    @adapter.adapts("hammer_nail", command="twist_eef", guard=None)
    def twist_policy(T_world_eef):
        """Docstring survives."""
        return np.array([0.1, 0, 0, 0, 0, 0.2])

    assert twist_policy.__name__ == "twist_policy" and "survives" in twist_policy.__doc__
    out = twist_policy(np.eye(4))
    np.testing.assert_allclose(out, se3.adjoint(se3.inverse(C)) @ np.array([0.1, 0, 0, 0, 0, 0.2]), atol=1e-12)

    @grasp_adapted(
        adapter, "hammer_nail", pose_key="ee", pose_layout="xyz_rotvec", action_key="ee_target", command="xyz_rotvec",
        guard=None,
    )
    def dict_policy(obs):
        return {"ee_target": obs["ee"], "gripper": 1.0}

    T = se3.exp(rng.normal(size=6) * 0.5)
    act = dict_policy({"ee": se3.to_xyz_rotvec(T), "image": None})
    assert act["gripper"] == 1.0
    np.testing.assert_allclose(se3.from_xyz_rotvec(act["ee_target"]), T, atol=1e-9)
    with pytest.raises(InvalidInputError, match="'ee'"):
        dict_policy({"wrong": 1})


def test_state_save_load_roundtrip(tmp_path, rng):
    S, D = (se3.exp(rng.normal(size=6) * 0.2) for _ in range(2))
    adapter, *_ = _setup(S, D)
    path = adapter.save(tmp_path / "state.json")
    fresh = GraspAdapter({"hammer": FixedAligner(np.eye(4))})
    fresh.load(path)
    np.testing.assert_allclose(
        fresh.correction("hammer_nail").C_eef, adapter.correction("hammer_nail").C_eef, atol=1e-12
    )
    assert fresh.correction("hammer_nail").grasp_id == adapter.correction("hammer_nail").grasp_id


def test_corrupt_state_is_refused(tmp_path, rng):
    S, D = (se3.exp(rng.normal(size=6) * 0.2) for _ in range(2))
    adapter, *_ = _setup(S, D)
    path = adapter.save(tmp_path / "state.json")
    doc = json.loads(path.read_text())
    doc["state"]["skills"]["hammer_nail"]["X_eef"][0][3] += 0.01
    path.write_text(json.dumps(doc))
    with pytest.raises(CorruptStateError, match="checksum"):
        GraspAdapter({"hammer": FixedAligner(np.eye(4))}).load(path)
    path.write_text(path.read_text()[:40])
    with pytest.raises(CorruptStateError, match="not an adapter state"):
        GraspAdapter({"hammer": FixedAligner(np.eye(4))}).load(path)
    adapter.save(path)
    with pytest.raises(UnknownObjectError, match="hammer"):
        GraspAdapter({"spoon": FixedAligner(np.eye(4))}).load(path)


def test_errors_are_clear():
    adapter = GraspAdapter({"hammer": FixedAligner(np.eye(4))})
    robot, cam = KinematicRobot(), BlankCamera()
    with pytest.raises(UnknownObjectError, match=r"unknown object .spoon.*hammer"):
        adapter.record_skill_grasp("stir", "spoon", robot, cam)
    with pytest.raises(NoSkillGraspError, match="no skill grasp recorded for skill 'hammer_nail'"):
        adapter.correction("hammer_nail")
    traj = PoseTrajectory.from_world_poses(np.stack([np.eye(4)] * 3), 0.1)
    with pytest.raises(NoSkillGraspError):
        adapter.adapt("hammer_nail", traj)
    adapter.record_skill_grasp("hammer_nail", "hammer", robot, cam)
    with pytest.raises(NoSkillGraspError, match="no deployment grasp of 'hammer'"):
        adapter.correction("hammer_nail")
    with pytest.raises(InvalidTransformError, match="NaN"):
        adapter.set_deployment_alignment("hammer", np.full((4, 4), np.nan))
    with pytest.raises(InvalidTransformError, match="not a rigid"):
        adapter.set_skill_alignment("x", "hammer", np.diag([2.0, 1, 1, 1]))
    with pytest.raises(ShapeError, match=r"\(4, 4\)"):
        adapter.set_skill_alignment("x", "hammer", np.eye(3))
    with pytest.raises(InvalidInputError, match="align"):
        adapter.add_object("bad", object())
    adapter.set_deployment_alignment("hammer", np.eye(4))
    policy = adapter.wrap_policy(lambda T: np.full((4, 4), np.nan), "hammer_nail", guard=None)
    with pytest.raises(InvalidTransformError, match="policy command"):
        policy(np.eye(4))
    with pytest.raises(InvalidInputError, match="unknown command kind"):
        adapter.wrap_policy(lambda T: T, "hammer_nail", command="joint")  # type: ignore[arg-type]
    # all of them are SkillAdaptErrors
    assert issubclass(UnknownObjectError, SkillAdaptError) and issubclass(NoSkillGraspError, SkillAdaptError)


def test_low_confidence_alignment_is_refused():
    class Unsure:
        def align(self, robot, camera):
            return Alignment(np.eye(4), 0.2, {})

    adapter = GraspAdapter({"glass": Unsure()}, min_confidence=0.5)
    with pytest.raises(LowConfidenceError, match=r"0\.200"):
        adapter.deploy("glass", KinematicRobot(), BlankCamera())
    assert len(adapter.rejected_alignments) == 1
