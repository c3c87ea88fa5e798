"""Recorded skills and how a corrective transform adapts them.

Three kinds of recorded skill (closed-loop policies are wrapped by :mod:`skilladapt.adaptation.adapter`):

* :class:`PoseTrajectory` — EEF poses relative to the skill's start pose (paper §III):
  ``{T_world_start · Δ_t}``; adapted: ``{T_world_start · Δ_t · C}``.
* :class:`TwistSequence` — EEF-frame (body) twists ``(v, w)`` held for ``dt`` each, as DOME
  records them; adapted twist by twist with ``Ad_{C⁻¹}``.
* :class:`DomeSkill` — a bottleneck pose, then a twist sequence (DOME's replay); the bottleneck
  is adapted as a pose and the twists as twists.

``adapt(skill, C)`` returns the adapted skill of the same type; the originals are never modified.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skilladapt.errors import CorruptStateError, InvalidInputError, ShapeError, SkillAdaptError
from skilladapt.geometry import se3
from skilladapt.geometry.correction import adapt_delta, adapt_pose, adapt_twist
from skilladapt.types import F64


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0:
        raise InvalidInputError(f"dt must be a positive, finite number of seconds; got {dt}")
    return dt


@dataclass(frozen=True)
class PoseTrajectory:
    """EEF pose targets ``T_world_start · T_start_eef[t]``, one every ``dt`` seconds."""

    T_world_start: F64
    T_start_eef: F64
    dt: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_world_start", se3.check_rigid(self.T_world_start, "T_world_start"))
        deltas = se3.check_rigid(self.T_start_eef, "T_start_eef", batch=True)
        if deltas.ndim != 3 or len(deltas) == 0:
            raise ShapeError(f"T_start_eef must have shape (N, 4, 4) with N >= 1; got {deltas.shape}")
        object.__setattr__(self, "T_start_eef", deltas)
        object.__setattr__(self, "dt", _check_dt(self.dt))

    @classmethod
    def from_world_poses(cls, T_world_eef: ArrayLike, dt: float) -> PoseTrajectory:
        """From absolute EEF poses ``(N, 4, 4)``; the first one becomes the start pose."""
        T = se3.check_rigid(T_world_eef, "T_world_eef", batch=True)
        if T.ndim != 3 or len(T) == 0:
            raise ShapeError(f"T_world_eef must have shape (N, 4, 4) with N >= 1; got {T.shape}")
        return cls(T[0], se3.inverse(T[0]) @ T, dt)

    def __len__(self) -> int:
        return len(self.T_start_eef)

    @property
    def duration_s(self) -> float:
        return len(self) * self.dt

    def world_poses(self) -> F64:
        """Absolute EEF targets ``(N, 4, 4)``."""
        return self.T_world_start @ self.T_start_eef

    def adapted(self, C_eef: ArrayLike) -> PoseTrajectory:
        """The trajectory whose tool poses under the deployment grasp equal this one's under the
        skill grasp: world poses ``T_world_start · Δ_t · C``."""
        C = se3.check_rigid(C_eef, "C_eef")
        return PoseTrajectory(adapt_pose(self.T_world_start, C), adapt_delta(self.T_start_eef, C), self.dt)

    def with_start(self, T_world_start: ArrayLike) -> PoseTrajectory:
        """The same relative motion from another start pose (e.g. a re-posed fixture)."""
        return PoseTrajectory(se3.check_rigid(T_world_start, "T_world_start"), self.T_start_eef, self.dt)


@dataclass(frozen=True)
class TwistSequence:
    """EEF-frame (body) twists ``(N, 6)`` ordered ``(v [m/s], w [rad/s])``, each held for ``dt``.

    Starting at ``T_world_eef``, step ``t`` moves the EEF to ``T_world_eef · exp(ξ_t · dt)``.
    """

    twists_eef: F64
    dt: float

    def __post_init__(self) -> None:
        xi = se3.check_vector(self.twists_eef, 6, "twists_eef", batch=True)
        if xi.ndim != 2 or len(xi) == 0:
            raise ShapeError(f"twists_eef must have shape (N, 6) with N >= 1; got {xi.shape}")
        object.__setattr__(self, "twists_eef", xi)
        object.__setattr__(self, "dt", _check_dt(self.dt))

    @classmethod
    def from_world_poses(cls, T_world_eef: ArrayLike, dt: float) -> TwistSequence:
        """The twists that move through consecutive poses ``(N+1, 4, 4)`` exactly."""
        T = se3.check_rigid(T_world_eef, "T_world_eef", batch=True)
        if T.ndim != 3 or len(T) < 2:
            raise ShapeError(f"T_world_eef must have shape (N+1, 4, 4) with N >= 1; got {T.shape}")
        rel = se3.inverse(T[:-1]) @ T[1:]
        return cls(se3.log(rel) / _check_dt(dt), dt)

    def __len__(self) -> int:
        return len(self.twists_eef)

    @property
    def duration_s(self) -> float:
        return len(self) * self.dt

    def steps(self) -> F64:
        """The EEF-frame displacement of each step, ``exp(ξ_t dt)`` ``(N, 4, 4)``."""
        return se3.exp(self.twists_eef * self.dt)

    def integrate(self, T_world_start: ArrayLike) -> F64:
        """World poses ``(N+1, 4, 4)`` visited from ``T_world_start`` (included first)."""
        T = se3.check_rigid(T_world_start, "T_world_start")
        out = np.empty((len(self) + 1, 4, 4))
        out[0] = T
        for i, step in enumerate(self.steps()):
            out[i + 1] = out[i] @ step
        return out

    def adapted(self, C_eef: ArrayLike) -> TwistSequence:
        """Each twist mapped by ``Ad_{C⁻¹}``: consecutive adapted poses differ by ``C⁻¹ Δ C``."""
        C = se3.check_rigid(C_eef, "C_eef")
        return TwistSequence(adapt_twist(self.twists_eef, C), self.dt)


@dataclass(frozen=True)
class DomeSkill:
    """DOME-style skill: reach the bottleneck pose, then replay the demonstration's EEF twists."""

    T_world_bottleneck: F64
    twists: TwistSequence

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_world_bottleneck", se3.check_rigid(self.T_world_bottleneck, "T_world_bottleneck"))
        if not isinstance(self.twists, TwistSequence):
            raise InvalidInputError(f"twists must be a TwistSequence; got {type(self.twists).__name__}")

    def world_poses(self) -> F64:
        """The poses the replay visits, bottleneck first ``(N+1, 4, 4)``."""
        return self.twists.integrate(self.T_world_bottleneck)

    def adapted(self, C_eef: ArrayLike) -> DomeSkill:
        C = se3.check_rigid(C_eef, "C_eef")
        return DomeSkill(adapt_pose(self.T_world_bottleneck, C), self.twists.adapted(C))

    def relocated(self, T_world_bottleneck: ArrayLike) -> DomeSkill:
        """The same interaction from another bottleneck (DOME re-approaches a moved object)."""
        return DomeSkill(se3.check_rigid(T_world_bottleneck, "T_world_bottleneck"), self.twists)


Skill = PoseTrajectory | TwistSequence | DomeSkill


def adapt(skill: Skill, C_eef: ArrayLike) -> Skill:
    """Adapt any recorded skill with the corrective transform ``C_eef`` (see each ``adapted``)."""
    if not isinstance(skill, PoseTrajectory | TwistSequence | DomeSkill):
        raise InvalidInputError(
            f"adapt() takes a PoseTrajectory, TwistSequence or DomeSkill; got {type(skill).__name__}. "
            "Wrap closed-loop policies with GraspAdapter.wrap_policy instead."
        )
    return skill.adapted(C_eef)


# --------------------------------------------------------------------------------------------
# persistence (npz + a JSON header; human-inspectable, no pickle)
# --------------------------------------------------------------------------------------------


def save_skill(skill: Skill, path: str | Path) -> Path:
    """Write a skill to ``path`` (``.npz``), atomically."""
    from skilladapt.io import atomic_write_bytes, npz_bytes

    arrays: dict[str, Any]
    if isinstance(skill, PoseTrajectory):
        arrays = {"kind": "pose_trajectory", "T_world_start": skill.T_world_start, "T_start_eef": skill.T_start_eef}
        dt = skill.dt
    elif isinstance(skill, TwistSequence):
        arrays = {"kind": "twist_sequence", "twists_eef": skill.twists_eef}
        dt = skill.dt
    elif isinstance(skill, DomeSkill):
        arrays = {"kind": "dome", "T_world_bottleneck": skill.T_world_bottleneck, "twists_eef": skill.twists.twists_eef}
        dt = skill.twists.dt
    else:
        raise InvalidInputError(f"save_skill takes a recorded skill; got {type(skill).__name__}")
    header = json.dumps({"kind": arrays.pop("kind"), "dt": dt, "format": 1})
    return atomic_write_bytes(Path(path), npz_bytes({"header": np.array(header), **arrays}))


#: what each kind of skill file holds besides its header: array name -> its shape (-1: any length >= 1)
SKILL_FIELDS: dict[str, dict[str, tuple[int, ...]]] = {
    "pose_trajectory": {"T_world_start": (4, 4), "T_start_eef": (-1, 4, 4)},
    "twist_sequence": {"twists_eef": (-1, 6)},
    "dome": {"T_world_bottleneck": (4, 4), "twists_eef": (-1, 6)},
}
#: the largest skill file :func:`load_skill` reads (bytes): ~8 h of poses at 100 Hz
MAX_SKILL_BYTES = 4 << 30


def load_skill(path: str | Path, *, max_bytes: int = MAX_SKILL_BYTES) -> Skill:
    """Read a skill written by :func:`save_skill`.

    Anything else is a :class:`~skilladapt.errors.CorruptStateError` saying what is wrong: a
    missing, truncated or garbled file, a directory or FIFO (refused without blocking, as
    :class:`~skilladapt.errors.UnsafeFileError`), a file over ``max_bytes``, a bad header, an
    unknown kind, a missing array, wrong shapes or dtypes (real floats expected), non-rigid poses."""
    from skilladapt.io import parse_npz, read_bytes

    path = Path(path)
    z = parse_npz(read_bytes(path, max_bytes, "skill file"), f"skill file {path}")
    try:
        h = z.get("header")
        if h is None or h.shape != () or h.dtype.kind != "U":
            raise ValueError("no text header (a 0-d string array 'header')")
        header = json.loads(str(h))
        if not isinstance(header, dict):
            raise ValueError("the header is not a JSON object")
        kind, dt = header.get("kind"), header.get("dt")
        if kind not in SKILL_FIELDS:
            raise CorruptStateError(
                f"{path} holds an unknown skill kind {kind!r}; expected pose_trajectory, twist_sequence or dome"
            )
        if isinstance(dt, bool) or not isinstance(dt, int | float):
            raise ValueError(f"dt must be a number of seconds; got {dt!r}")
        arrays: dict[str, F64] = {}
        for name, shape in SKILL_FIELDS[kind].items():
            a = z.get(name)
            if a is None:
                raise ValueError(f"the {kind} skill lacks its array {name!r}")
            fits = a.ndim == len(shape) and all(w in (-1, g) for w, g in zip(shape, a.shape, strict=True))
            if a.dtype.kind not in "fiu" or not fits:
                want = "(" + ", ".join("N" if w == -1 else str(w) for w in shape) + ")"
                raise ValueError(f"{name} is {a.shape} {a.dtype}; expected real numbers of shape {want}")
            arrays[name] = a.astype(np.float64)
        if kind == "pose_trajectory":
            return PoseTrajectory(arrays["T_world_start"], arrays["T_start_eef"], float(dt))
        if kind == "twist_sequence":
            return TwistSequence(arrays["twists_eef"], float(dt))
        return DomeSkill(arrays["T_world_bottleneck"], TwistSequence(arrays["twists_eef"], float(dt)))
    except CorruptStateError:
        raise
    except (ValueError, KeyError, TypeError, json.JSONDecodeError, SkillAdaptError) as exc:
        raise CorruptStateError(f"cannot read a skill from {path}: {exc}") from exc
