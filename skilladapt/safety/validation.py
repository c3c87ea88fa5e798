"""Validation of commands and corrections at the safety boundary.

:func:`validate_command`: no NaN (quiet or signalling, any sign) and no ±inf anywhere, numeric real
dtype only (a torch tensor is detached first), a known command kind (:mod:`skilladapt.geometry.commands`;
``layout`` is this module's older name for it) and frame, plausible magnitudes, and for 4x4 kinds a
rigid transform by the package's one rule and tolerance, :func:`skilladapt.geometry.se3.rigidity_residual`
≤ :data:`skilladapt.geometry.se3.RIGID_ATOL` (libfranka rejects
non-finite values and non-homogeneous poses the same way; MoveIt Servo rejects NaN commands).
:func:`validate_correction`: a corrective transform is only applied while it is fresh (robot time),
for the expected object and grasp, inside the trained range and with a finite confidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import InvalidInputError, UnsafeCommandError
from skilladapt.geometry import se3
from skilladapt.geometry.commands import COMMAND_KINDS, CommandSpec, command_kind, registered
from skilladapt.geometry.commands import untorch as _untorch
from skilladapt.safety.errors import (
    CommandShapeError,
    CorrectionMismatchError,
    CorrectionOutOfRangeError,
    ImplausibleCommandError,
    MissingCorrectionError,
    NonFiniteCommandError,
    NonRigidCommandError,
    StaleCorrectionError,
    UnknownCommandLayoutError,
    UnknownFrameError,
    UntrustedCorrectionError,
)
from skilladapt.safety.limits import CorrectionBounds
from skilladapt.types import F64

#: Largest absolute entry accepted in any command (m, rad, m/s, rad/s): anything bigger is not a
#: plausible EEF command and would overflow to inf in the products downstream.
MAX_ABS_VALUE = 1e6
#: Largest rotation-vector angle accepted in an ``xyz_rotvec`` command (rad).
MAX_ROTVEC_ANGLE = 2.0 * math.pi


#: A command kind of :mod:`skilladapt.geometry.commands` (this module's older name for it).
CommandLayout = CommandSpec

#: The core command kinds :func:`validate_command` knows (from the registry,
#: :data:`skilladapt.geometry.commands.COMMAND_KINDS`; a kind an integration registers is accepted
#: too). A chunk of ``K >= 1`` commands has shape ``(K, *shape)``.
LAYOUTS: dict[str, CommandSpec] = {name: command_kind(name) for name in COMMAND_KINDS}
FRAMES = ("world", "eef")


def _layout(kind: object, layout: object = None) -> CommandSpec:
    """The registered kind ``kind`` (or, by its older keyword, ``layout``)."""
    if layout is not None:
        if kind is not None and kind != layout:
            raise InvalidInputError(f"give the command kind once; got kind={kind!r} and layout={layout!r}")
        kind = layout
    try:
        return command_kind(kind)
    except InvalidInputError:
        raise UnknownCommandLayoutError(
            f"unknown command kind {kind!r}; expected one of {sorted(registered())}"
        ) from None


def _real_array(x: object, what: str) -> F64:
    """``x`` as a float64 array, refusing anything that is not real numbers (bool, complex, object…)."""
    try:
        x = _untorch(x)
        raw = x if isinstance(x, np.ndarray) else np.asarray(x)
    except (TypeError, ValueError, RuntimeError, OverflowError) as exc:
        raise CommandShapeError(f"{what} is not a rectangular numeric array ({type(x).__name__}): {exc}") from exc
    if raw.dtype.kind not in "fiu":
        raise UnknownCommandLayoutError(
            f"{what} has dtype {raw.dtype} ({type(x).__name__}); expected real numbers (float or integer)"
        )
    try:
        with np.errstate(invalid="ignore"):  # a float32 signalling NaN warns on the cast; it is caught below
            return np.array(raw, dtype=np.float64)  # a copy: the caller cannot change it after validation
    except (TypeError, ValueError, OverflowError) as exc:  # pragma: no cover - numeric kinds convert
        raise UnknownCommandLayoutError(f"{what} cannot be converted to float64: {exc}") from exc


def _check_finite(arr: F64, what: str) -> None:
    """The package's one finiteness check: :class:`NonFiniteCommandError` naming the first NaN / ±inf."""
    finite = np.isfinite(arr)
    if finite.all():
        return
    bad = np.argwhere(~finite)
    idx = tuple(int(i) for i in bad[0])
    v = arr[idx]
    kind = "NaN" if np.isnan(v) else ("+inf" if np.real(v) > 0 else "-inf")
    raise NonFiniteCommandError(
        f"{what} contains {kind} at index {idx} ({len(bad)} non-finite of {arr.size} values); "
        "expected finite values (no NaN or inf), nothing was sent"
    )


def check_finite(x: object, what: str) -> None:
    """:func:`_check_finite` of any value: floating or complex arrays, numbers and torch tensors are
    checked; anything else (strings, flags, ``None``, integers, objects) passes, for later steps."""
    if isinstance(x, bool | str | bytes) or x is None:
        return
    try:
        arr = np.asarray(_untorch(x))
    except Exception:  # exotic objects are left to later steps
        return
    if arr.dtype.kind in "fc":
        _check_finite(arr, what)


def describe_non_rigid(T: F64) -> str:
    """What makes a finite ``(..., 4, 4)`` fail :func:`skilladapt.geometry.se3.is_rigid` (the worst element)."""
    T = np.asarray(T, dtype=np.float64)
    res = se3.rigidity_residual(T)
    k = np.unravel_index(int(np.argmax(res)), res.shape) if res.ndim else ()
    M = T[k]
    R = M[:3, :3]
    gram = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    last = float(np.max(np.abs(M[3] - np.array([0.0, 0.0, 0.0, 1.0]))))
    where = f" (chunk element {k[0]})" if len(k) else ""
    if det <= 0.0:
        why = f"rotation has determinant {det:.6f} (a reflection); expected +1"
    elif gram >= max(abs(det - 1.0), last):
        why = f"rotation is not orthonormal: max |RᵀR - I| = {gram:.3g}"
    elif abs(det - 1.0) >= last:
        why = f"rotation has determinant {det:.9f}; expected 1"
    else:
        why = f"last row is {np.array2string(M[3], precision=9)}; expected [0, 0, 0, 1]"
    return f"{why}{where}; expected residual within {se3.RIGID_ATOL:g} (skilladapt.geometry.se3.check_rigid's rule)"


def _check_rigid(arr: F64, what: str) -> None:
    if arr.ndim == 2:
        bad = se3.rigidity_residual_one(arr) > se3.RIGID_ATOL
    else:
        bad = bool((se3.rigidity_residual(arr) > se3.RIGID_ATOL).any())
    if bad:
        raise NonRigidCommandError(f"{what} is not a rigid transform: {describe_non_rigid(arr)}; nothing was sent")


def _check_magnitude(arr: F64, what: str, max_abs: float) -> None:
    peak = float(np.max(np.abs(arr)))
    if peak > max_abs:
        raise ImplausibleCommandError(
            f"{what} has an entry of magnitude {peak:.3g}; expected |entries| <= {max_abs:g} (m, rad, m/s, rad/s)"
        )


def _check_rotvec(arr: F64, what: str) -> None:
    angle = float(np.max(np.linalg.norm(arr[..., 3:], axis=-1)))
    if angle > MAX_ROTVEC_ANGLE:
        raise ImplausibleCommandError(f"{what} has a rotation vector of angle {angle:.6g} rad; expected at most 2π")


def _check_frame(spec: CommandSpec, frame: object) -> None:
    if frame is None:
        return
    if frame not in FRAMES:
        raise UnknownFrameError(f"unknown frame {frame!r} for a {spec.name} command; expected one of {FRAMES}")
    if frame != spec.frame:
        raise UnknownFrameError(
            f"a {spec.name} command ({spec.description}) is expressed in the {spec.frame!r} frame; got {frame!r}"
        )


def _check_shape(arr: F64, spec: CommandSpec, what: str, allow_chunk: bool) -> None:
    n = len(spec.shape)
    single = arr.shape == spec.shape
    chunk = allow_chunk and arr.ndim == n + 1 and arr.shape[1:] == spec.shape and arr.shape[0] >= 1
    if not (single or chunk):
        want = f"{spec.shape}" + (f" or (K, {', '.join(map(str, spec.shape))}) with K >= 1" if allow_chunk else "")
        raise CommandShapeError(f"{what} has shape {arr.shape}; expected {want} ({spec.description})")


def validate_command(
    command: ArrayLike,
    kind: str | None = None,
    *,
    frame: str | None = None,
    max_abs: float = MAX_ABS_VALUE,
    allow_chunk: bool = True,
    layout: str | None = None,
) -> F64:
    """Validate one command, or a chunk ``(K, …)`` of ``K >= 1``, and return it as a float64 copy.

    ``kind`` (``layout=`` is its older keyword) is a command kind of :mod:`skilladapt.geometry.commands`:
    one of :data:`LAYOUTS` (``"pose"``, ``"delta_eef"`` (4x4), ``"twist_eef"``, ``"twist_world"``,
    ``"xyz_rotvec"`` (6)) or one an integration registered; ``frame``, if given, must be ``"world"`` or
    ``"eef"`` and match the kind's frame. Raises (all :class:`UnsafeCommandError`): :class:`UnknownCommandLayoutError`
    (unknown kind, non-real dtype), :class:`UnknownFrameError`, :class:`CommandShapeError`,
    :class:`NonFiniteCommandError` (NaN, signalling NaN, ±inf), :class:`ImplausibleCommandError`
    (``|entry| > max_abs``, rotation vector angle > 2π), :class:`NonRigidCommandError` (4x4 kinds).
    """
    spec = _layout(kind, layout)
    _check_frame(spec, frame)
    what = f"{spec.name} command"
    arr = _real_array(command, what)
    _check_shape(arr, spec, what, allow_chunk)
    _check_finite(arr, what)
    _check_magnitude(arr, what, max_abs)
    if spec.shape == (4, 4):
        _check_rigid(arr, what)
    elif spec.name == "xyz_rotvec":
        _check_rotvec(arr, what)
    return arr


def validate_pose(T: ArrayLike, name: str = "pose") -> F64:
    """A single 4x4 rigid pose (measured or commanded), as :func:`validate_command` ``"pose"``."""
    try:
        return validate_command(T, "pose", allow_chunk=False)
    except UnsafeCommandError as exc:
        raise type(exc)(f"{name}: {exc}") from None


def command_to_pose(
    command: ArrayLike,
    kind: str | None = None,
    T_world_eef_ref: ArrayLike | None = None,
    dt: float | None = None,
    *,
    layout: str | None = None,
) -> F64:
    """Validate a command of any kind (a registered command kind of :mod:`skilladapt.geometry.commands`;
    ``layout=`` is its older keyword) and turn it into absolute ``T_world_eef`` target(s).

    ``pose`` / ``xyz_rotvec`` are absolute. ``delta_eef`` is applied as ``T_ref · Δ``, ``twist_eef`` as
    ``T_ref · exp(ξ dt)`` and ``twist_world`` (linear velocity of the EEF origin and angular velocity,
    both in the world frame) as ``p + v dt``, ``exp(w dt) R``; a chunk of relative commands is applied
    one after the other (:meth:`~skilladapt.geometry.commands.CommandSpec.to_pose`). Returns ``(4, 4)``
    or ``(K, 4, 4)``, validated again.
    """
    spec = _layout(kind, layout)
    arr = validate_command(command, spec.name)
    single = arr.shape == spec.shape
    chunk = arr[None] if single else arr
    T: F64 | None = None
    dt_s: float | None = None
    if spec.relative:
        if T_world_eef_ref is None:
            raise InvalidInputError(f"a {spec.name} command needs T_world_eef_ref, the pose it is relative to")
        T = validate_pose(T_world_eef_ref, "T_world_eef_ref")
        if spec.velocity:
            if dt is None or not math.isfinite(float(dt)) or float(dt) <= 0:
                raise InvalidInputError(f"a {spec.name} command needs a positive, finite dt; got {dt!r}")
            dt_s = float(dt)
    out = validate_command(spec.to_pose(chunk, T, dt_s), "pose")
    return out[0] if single else out


# --------------------------------------------------------------------------------------------
# corrections
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CorrectionStamp:
    """A corrective transform with what it is valid for: the object, the deployment grasp, when it
    was computed (seconds on the robot's clock, :meth:`skilladapt.protocols.Robot.now`) and, optionally,
    the alignment's confidence in [0, 1] (``None``: not reported)."""

    C_eef: F64
    object: str
    grasp_id: str
    created_at: float
    confidence: Any = None


def combined_confidence(*values: float) -> float:
    """The confidence of a result built from several alignments: the smallest, NaN if any is not finite
    (``min(1.0, nan)`` is 1.0: never fail open)."""
    vals = [float(v) for v in values]
    return min(vals) if vals and all(math.isfinite(v) for v in vals) else math.nan


def check_confidence(confidence: object, min_confidence: float = 0.0, what: str = "correction") -> float:
    """A confidence as a float in [0, 1] and at least ``min_confidence``, else
    :class:`UntrustedCorrectionError` (NaN, None, a string, a bool, out of range: never fails open)."""
    if isinstance(confidence, bool) or not isinstance(confidence, int | float | np.integer | np.floating):
        raise UntrustedCorrectionError(
            f"{what} has confidence {confidence!r} ({type(confidence).__name__}); expected a number in [0, 1]"
        )
    c = float(confidence)
    if not (math.isfinite(c) and 0.0 <= c <= 1.0):
        raise UntrustedCorrectionError(f"{what} has confidence {c!r}; expected a finite number in [0, 1]")
    if c < min_confidence:
        raise UntrustedCorrectionError(
            f"{what} has confidence {c:.3f}, below the minimum {min_confidence:.3f}; not applied"
        )
    return c


def _check_stamp_fields(c: Any) -> None:
    if not isinstance(c.object, str) or not isinstance(c.grasp_id, str):
        raise CorrectionMismatchError(
            f"a CorrectionStamp names its object and grasp with strings; got {type(c.object).__name__} / "
            f"{type(c.grasp_id).__name__}"
        )


def validate_correction(
    correction_like: object,
    *,
    expected_object: str,
    expected_grasp_id: str,
    now: float,
    max_age_s: float,
    bounds: CorrectionBounds | None = None,
    min_confidence: float | None = None,
    future_tolerance_s: float = 1e-3,
) -> F64:
    """Return ``C_eef`` of a :class:`CorrectionStamp` if it may be applied now, else raise.

    Raises :class:`MissingCorrectionError` (``None`` or not a stamp), :class:`NonFiniteCommandError` /
    :class:`NonRigidCommandError` (C itself), :class:`CorrectionMismatchError` (object or grasp),
    :class:`StaleCorrectionError` (older than ``max_age_s`` of robot time, or stamped more than
    ``future_tolerance_s`` in the future: clocks that disagree), :class:`CorrectionOutOfRangeError`
    (outside ``bounds``), :class:`UntrustedCorrectionError` (with ``min_confidence``, or whenever the
    stamp carries one: a confidence that is not a finite number in [0, 1] or is below the minimum).
    """
    if correction_like is None:
        raise MissingCorrectionError(
            f"no corrective transform for object {expected_object!r}, grasp {expected_grasp_id!r}; "
            "expected a CorrectionStamp (align the deployment grasp first)"
        )
    if not isinstance(correction_like, CorrectionStamp):
        raise MissingCorrectionError(
            f"a corrective transform must come as a CorrectionStamp (C_eef, object, grasp_id, created_at); "
            f"got {type(correction_like).__name__}"
        )
    c = correction_like
    _check_stamp_fields(c)
    try:
        C = validate_command(c.C_eef, "pose", allow_chunk=False)
    except UnsafeCommandError as exc:
        raise type(exc)(f"corrective transform C_eef for {c.object!r}/{c.grasp_id!r}: {exc}") from None
    if c.object != expected_object:
        raise CorrectionMismatchError(
            f"corrective transform was computed for object {c.object!r}; expected {expected_object!r}"
        )
    if c.grasp_id != expected_grasp_id:
        raise CorrectionMismatchError(
            f"corrective transform for {c.object!r} was computed for grasp {c.grasp_id!r}; "
            f"expected grasp {expected_grasp_id!r} (re-align after a regrasp)"
        )
    _check_age(c, now, max_age_s, future_tolerance_s)
    if bounds is not None:
        if not isinstance(bounds, CorrectionBounds):
            raise InvalidInputError(f"bounds must be a CorrectionBounds; got {type(bounds).__name__}")
        why = bounds.violation(C)
        if why is not None:
            raise CorrectionOutOfRangeError(
                f"corrective transform for {c.object!r} is outside the range its models were trained on: {why}"
            )
    if c.confidence is not None or min_confidence is not None:
        check_confidence(c.confidence, 0.0 if min_confidence is None else float(min_confidence),
                         f"corrective transform for {c.object!r}")
    return C


def _check_age(c: CorrectionStamp, now: object, max_age_s: object, future_tolerance_s: float) -> None:
    try:
        if any(isinstance(x, bool | str | bytes) for x in (c.created_at, now, max_age_s)):
            raise TypeError("a timestamp must be a number, not a bool or a string")
        created, t_now, max_age = float(c.created_at), float(now), float(max_age_s)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise StaleCorrectionError(f"correction timestamps must be numbers: {exc}") from None
    if not (math.isfinite(created) and math.isfinite(t_now)) or not max_age > 0:
        raise StaleCorrectionError(
            f"correction timestamps must be finite and max_age_s positive; got created_at={created}, "
            f"now={t_now}, max_age_s={max_age}"
        )
    age = t_now - created
    if age > max_age:
        raise StaleCorrectionError(
            f"corrective transform for {c.object!r}/{c.grasp_id!r} is {age:.3f} s old; expected at most "
            f"{max_age:g} s (robot time)"
        )
    if age < -future_tolerance_s:
        raise StaleCorrectionError(
            f"corrective transform is stamped {-age:.3f} s in the future (created_at={created}, now={t_now}); "
            "expected a timestamp from the robot's clock"
        )
