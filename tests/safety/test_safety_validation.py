"""Command validation at the adapter's boundary: layouts, frames, dtypes, NaN/inf, rigidity (two-sided)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skilladapt import safety as sf
from skilladapt.errors import InvalidTransformError, ShapeError, SkillAdaptError, UnsafeCommandError
from skilladapt.geometry import se3

HOME = se3.make(se3.so3_exp(np.array([0.3, -0.2, 0.1])), np.array([0.5, 0.1, 0.3]))

ERRORS = [
    sf.NonFiniteCommandError, sf.NonRigidCommandError, sf.ImplausibleCommandError, sf.UnknownCommandLayoutError,
    sf.CommandShapeError, sf.UnknownFrameError, sf.StepLimitExceededError, sf.JumpLimitExceededError,
    sf.FirstCommandJumpError, sf.WorkspaceViolationError, sf.StaleCorrectionError, sf.MissingCorrectionError,
    sf.CorrectionMismatchError, sf.CorrectionOutOfRangeError, sf.GuardHaltedError, sf.TransitionRefusedError,
]


@pytest.mark.parametrize("cls", ERRORS)
def test_every_error_is_an_unsafe_command_error(cls: type[Exception]) -> None:
    assert issubclass(cls, UnsafeCommandError) and issubclass(cls, SkillAdaptError)
    assert isinstance(getattr(cls, "code", None), str)


def test_error_hierarchy_matches_builtin_families() -> None:
    assert issubclass(sf.NonRigidCommandError, InvalidTransformError)
    assert issubclass(sf.NonFiniteCommandError, InvalidTransformError)
    assert issubclass(sf.CommandShapeError, ShapeError)
    assert issubclass(sf.NonRigidCommandError, ValueError) and issubclass(sf.NonRigidCommandError, RuntimeError)


VALID = {
    "pose": HOME,
    "delta_eef": se3.from_xyz_rotvec([0.001, 0, 0, 0, 0, 0.002]),
    "twist_eef": np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.1]),
    "twist_world": np.array([0.0, 0.02, 0.0, 0.1, 0.0, 0.0]),
    "xyz_rotvec": se3.to_xyz_rotvec(HOME),
}


@pytest.mark.parametrize("layout", sorted(sf.LAYOUTS))
def test_valid_commands_and_chunks_pass_as_float64_copies(layout: str) -> None:
    cmd = VALID[layout]
    out = sf.validate_command(cmd, layout, frame=sf.LAYOUTS[layout].frame)
    assert out.dtype == np.float64 and np.array_equal(out, cmd) and out is not cmd
    chunk = np.stack([cmd] * 3)
    assert sf.validate_command(chunk, layout).shape == chunk.shape
    assert sf.validate_command(cmd.astype(np.float32), layout).dtype == np.float64
    with pytest.raises(sf.CommandShapeError, match="expected"):
        sf.validate_command(chunk, layout, allow_chunk=False)
    with pytest.raises(sf.CommandShapeError):
        sf.validate_command(chunk[:0], layout)  # an empty chunk is not a command


def _snan() -> float:
    return float(np.array([0x7FF0000000000001], dtype=np.uint64).view(np.float64)[0])


@pytest.mark.parametrize("layout", sorted(sf.LAYOUTS))
@pytest.mark.parametrize("bad", [math.nan, -math.nan, "snan", math.inf, -math.inf])
def test_non_finite_values_are_rejected_everywhere(layout: str, bad: object) -> None:
    value = _snan() if bad == "snan" else float(bad)  # type: ignore[arg-type]
    base = VALID[layout]
    for idx in np.ndindex(base.shape):
        cmd = base.copy()
        cmd[idx] = value
        with pytest.raises(sf.NonFiniteCommandError, match="expected finite"):
            sf.validate_command(cmd, layout)


def test_signalling_nan_float32_is_rejected() -> None:
    cmd = HOME.astype(np.float32)
    cmd[0, 3] = np.array([0x7FA00000], dtype=np.uint32).view(np.float32)[0]
    with np.errstate(invalid="ignore"):
        assert np.isnan(cmd[0, 3])
    with pytest.raises(sf.NonFiniteCommandError):
        sf.validate_command(cmd, "pose")


def _unit_column_off(eps: float) -> np.ndarray:
    T = HOME.copy()
    T[:3, 1] *= 1.0 + eps
    return T


def _non_orthogonal(cos: float) -> np.ndarray:
    T = HOME.copy()
    c = T[:3, 0] + (cos / math.sqrt(1.0 - cos * cos)) * T[:3, 2]
    T[:3, 0] = c / np.linalg.norm(c)
    return T


def _last_row_off(eps: float, k: int) -> np.ndarray:
    T = HOME.copy()
    T[3, k] += eps
    return T


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_column_length_tolerance_two_sided(sign: float) -> None:
    """One rule in the package (se3.rigidity_residual: |RᵀR - I| <= 1e-5): a column of length 1 + ε
    has a Gram diagonal 2ε + ε², so the boundary is at ε ≈ 0.5e-5."""
    sf.validate_command(_unit_column_off(sign * 0.49e-5), "pose")
    with pytest.raises(sf.NonRigidCommandError, match="orthonormal"):
        sf.validate_command(_unit_column_off(sign * 0.51e-5), "pose")


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_column_orthogonality_tolerance_two_sided(sign: float) -> None:
    T_ok = _non_orthogonal(sign * 0.99e-5)
    assert abs(T_ok[:3, 0] @ T_ok[:3, 2]) == pytest.approx(0.99e-5, rel=1e-6)
    sf.validate_command(T_ok, "pose")
    with pytest.raises(sf.NonRigidCommandError, match="orthonormal"):
        sf.validate_command(_non_orthogonal(sign * 1.01e-5), "pose")


@pytest.mark.parametrize("k", range(4))
def test_last_row_tolerance_two_sided(k: int) -> None:
    sf.validate_command(_last_row_off(0.99e-5, k), "pose")
    with pytest.raises(sf.NonRigidCommandError, match="last row"):
        sf.validate_command(_last_row_off(1.01e-5, k), "delta_eef")


def test_reflection_is_rejected() -> None:
    T = HOME.copy()
    T[:3, 2] *= -1.0
    with pytest.raises(sf.NonRigidCommandError, match="determinant"):
        sf.validate_command(T, "pose")


def test_chunk_with_one_bad_element_is_rejected_and_named() -> None:
    chunk = np.stack([HOME] * 5)
    chunk[3, :3, 0] *= 1.001
    with pytest.raises(sf.NonRigidCommandError, match="chunk element 3"):
        sf.validate_command(chunk, "pose")


def test_fast_and_batched_rigidity_checks_agree() -> None:
    rng = np.random.default_rng(3)
    for _ in range(2000):
        T = se3.random_uniform_box(rng, 1.0, 3.0)
        i, j = rng.integers(0, 4), rng.integers(0, 4)
        T[i, j] += rng.choice([0.0, 1.0]) * rng.normal() * 10 ** rng.uniform(-7, -3)
        assert se3.rigidity_residual_one(T) == pytest.approx(float(se3.rigidity_residual(T)), rel=1e-9, abs=1e-15)
        assert (se3.rigidity_residual_one(T) <= se3.RIGID_ATOL) == bool(se3.is_rigid(T))


def test_the_guard_and_se3_check_rigid_agree_on_every_pose() -> None:
    """One rigidity rule and one tolerance: validate_command accepts exactly what se3.check_rigid accepts."""
    rng = np.random.default_rng(4)
    for _ in range(2000):
        T = se3.random_uniform_box(rng, 1.0, 3.0)
        T[rng.integers(0, 4), rng.integers(0, 4)] += rng.normal() * 10 ** rng.uniform(-7, -3)
        try:
            se3.check_rigid(T)
            se3_ok = True
        except sf.InvalidTransformError:
            se3_ok = False
        try:
            sf.validate_command(T, "pose")
            guard_ok = True
        except sf.NonRigidCommandError:
            guard_ok = False
        assert se3_ok == guard_ok


@pytest.mark.parametrize("layout", ["Pose", "pose ", "joint_positions", "", None, 4, ("pose",)])
def test_unknown_layout(layout: object) -> None:
    with pytest.raises(sf.UnknownCommandLayoutError, match="expected one of"):
        sf.validate_command(HOME, layout)  # type: ignore[arg-type]


@pytest.mark.parametrize(("layout", "frame"), [("pose", "eef"), ("twist_eef", "world"), ("pose", "base"), ("pose", "")])
def test_unknown_or_mismatched_frame(layout: str, frame: str) -> None:
    with pytest.raises(sf.UnknownFrameError):
        sf.validate_command(VALID[layout], layout, frame=frame)


@pytest.mark.parametrize(
    "value",
    [
        HOME.astype(np.complex128),
        np.eye(4, dtype=bool),
        HOME.astype(str),
        np.array([[1.0, 0.0, 0.0, 0.0]] * 3 + [[0.0, 0.0, 0.0, None]], dtype=object),
        [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
        {"T": HOME},
        "eye(4)",
        None,
    ],
)
def test_non_numeric_inputs_are_rejected(value: object) -> None:
    with pytest.raises(sf.UnknownCommandLayoutError):
        sf.validate_command(value, "pose")  # type: ignore[arg-type]


@pytest.mark.parametrize("shape", [(3, 3), (4, 3), (16,), (), (4, 4, 1), (2, 2, 4, 4)])
def test_wrong_shapes_are_rejected(shape: tuple[int, ...]) -> None:
    with pytest.raises(sf.CommandShapeError, match="expected"):
        sf.validate_command(np.zeros(shape), "pose")


def test_implausible_magnitudes_two_sided() -> None:
    twist = VALID["twist_eef"].copy()
    twist[0] = 0.999e6
    sf.validate_command(twist, "twist_eef")
    twist[0] = 1.001e6
    with pytest.raises(sf.ImplausibleCommandError):
        sf.validate_command(twist, "twist_eef")
    rv = VALID["xyz_rotvec"].copy()
    rv[3:] = np.array([1.0, 0.0, 0.0]) * (2 * math.pi - 1e-6)
    sf.validate_command(rv, "xyz_rotvec")
    rv[3:] = np.array([1.0, 0.0, 0.0]) * (2 * math.pi + 1e-6)
    with pytest.raises(sf.ImplausibleCommandError, match="2π"):
        sf.validate_command(rv, "xyz_rotvec")


def test_command_to_pose_for_every_layout() -> None:
    dt = 0.01
    ref = HOME
    assert np.allclose(sf.command_to_pose(HOME, "pose"), HOME)
    assert np.allclose(sf.command_to_pose(se3.to_xyz_rotvec(HOME), "xyz_rotvec"), HOME, atol=1e-12)
    D = VALID["delta_eef"]
    assert np.allclose(sf.command_to_pose(D, "delta_eef", ref), ref @ D)
    xi = VALID["twist_eef"]
    assert np.allclose(sf.command_to_pose(xi, "twist_eef", ref, dt), ref @ se3.exp(xi * dt))
    chunk = sf.command_to_pose(np.stack([xi, xi]), "twist_eef", ref, dt)
    assert np.allclose(chunk[1], ref @ se3.exp(xi * dt) @ se3.exp(xi * dt))
    w = VALID["twist_world"]
    T = sf.command_to_pose(w, "twist_world", ref, dt)
    assert np.allclose(T[:3, 3], ref[:3, 3] + w[:3] * dt)
    assert np.allclose(T[:3, :3], se3.so3_exp(w[3:] * dt) @ ref[:3, :3])
    with pytest.raises(sf.InvalidInputError, match="T_world_eef_ref"):
        sf.command_to_pose(xi, "twist_eef")
    with pytest.raises(sf.InvalidInputError, match="dt"):
        sf.command_to_pose(xi, "twist_eef", ref, None)


def test_the_layouts_are_the_command_registry_and_the_old_keyword_still_works() -> None:
    from skilladapt.geometry import commands

    assert list(sf.LAYOUTS) == list(commands.COMMAND_KINDS)
    assert all(sf.LAYOUTS[k] is commands.command_kind(k) for k in sf.LAYOUTS)
    xi = VALID["twist_eef"]
    assert np.array_equal(sf.validate_command(xi, layout="twist_eef"), sf.validate_command(xi, "twist_eef"))
    assert np.array_equal(sf.command_to_pose(xi, layout="twist_eef", T_world_eef_ref=HOME, dt=0.01),
                          sf.command_to_pose(xi, "twist_eef", HOME, 0.01))
    with pytest.raises(sf.InvalidInputError, match="once"):
        sf.validate_command(xi, "twist_eef", layout="pose")
    with pytest.raises(sf.UnknownCommandLayoutError, match="expected one of"):
        sf.validate_command(xi)


def test_messages_say_what_was_wrong_and_what_was_expected() -> None:
    T = HOME.copy()
    T[1, 3] = math.inf
    with pytest.raises(sf.NonFiniteCommandError) as info:
        sf.validate_command(T, "pose")
    msg = str(info.value)
    assert "+inf" in msg and "(1, 3)" in msg and "expected finite" in msg


def test_the_fast_single_rotation_functions_agree_with_se3s_batched_ones() -> None:
    rng = np.random.default_rng(7)
    for _ in range(2000):
        w = rng.normal(size=3) * 10 ** rng.uniform(-9, 0.5)
        np.testing.assert_allclose(se3.so3_exp_one(w), se3.so3_exp(w), atol=1e-12)
        R = se3.random_rotation(rng)
        np.testing.assert_allclose(se3.so3_log_one(R), se3.so3_log(R), atol=1e-9)
    near_pi = se3.so3_exp(np.array([math.pi - 1e-4, 0.0, 0.0]))
    np.testing.assert_allclose(se3.so3_log_one(near_pi), se3.so3_log(near_pi), atol=1e-12)


def test_a_combined_confidence_is_the_smallest_and_never_fails_open() -> None:
    assert sf.combined_confidence(0.9, 0.4) == 0.4
    assert sf.combined_confidence(0.7) == 0.7
    for values in [(1.0, math.nan), (math.nan, 0.9), (0.8, math.inf), ()]:
        c = sf.combined_confidence(*values)
        assert math.isnan(c)
        with pytest.raises(sf.UntrustedCorrectionError):
            sf.check_confidence(c, 0.0)
