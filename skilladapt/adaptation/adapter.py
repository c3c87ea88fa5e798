"""GraspAdapter: per-object aligners, the skill grasp once per skill, C once per deployment grasp.

Typical use (paper, Algorithms 2 and 3)::

    adapter = GraspAdapter({"hammer": hammer_aligner})
    adapter.record_skill_grasp("hammer_nail", "hammer", robot, camera)   # once, when the skill is taught
    ...                                                                  # later, holding the hammer anew
    correction = adapter.deploy("hammer", robot, camera)                 # aligns the new grasp
    skill = adapter.adapt("hammer_nail", recorded_skill)                 # recorded skills
    policy = adapter.wrap_policy(my_policy, "hammer_nail", command="pose")  # closed-loop policies

``S_X`` (skill-grasp alignment) is stored per skill; ``D_X`` (deployment-grasp alignment) per
object, since the robot holds one grasp of an object at a time; ``C = S_X⁻¹ · D_X`` per skill.
The adapter never needs the reference pose or the camera calibration.

:class:`~skilladapt.adaptation.correction.Correction` (the gate every use of ``C`` goes through) and
the saved state (:mod:`skilladapt.adaptation.state`) live in their own modules; both are importable
from here. The aligners' optional capabilities are declared in :mod:`skilladapt.adaptation.aligner`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from numpy.typing import ArrayLike

from skilladapt.adaptation.aligner import Aligner, Alignment, capabilities
from skilladapt.adaptation.correction import DEFAULT_MAX_CORRECTION_AGE_S as DEFAULT_MAX_CORRECTION_AGE_S
from skilladapt.adaptation.correction import Correction as Correction
from skilladapt.adaptation.policy import AdaptedPolicy as AdaptedPolicy
from skilladapt.adaptation.skills import Skill, adapt
from skilladapt.adaptation.state import STATE_FORMAT as STATE_FORMAT
from skilladapt.adaptation.state import AlignmentRecord, read_state, write_state
from skilladapt.errors import (
    InvalidInputError,
    LowConfidenceError,
    NoSkillGraspError,
    UnknownObjectError,
)
from skilladapt.geometry import se3
from skilladapt.geometry.commands import COMMAND_KINDS as COMMAND_KINDS  # re-exported: callers import them from here
from skilladapt.geometry.commands import CommandKind as CommandKind
from skilladapt.geometry.correction import (
    corrective_transform,
)
from skilladapt.geometry.grasp_family import PlanarGrasps, check_grasp_family, project_with_info
from skilladapt.protocols import Camera, Robot
from skilladapt.safety import DEFAULT_GUARD, CorrectionBounds, check_confidence, combined_confidence
from skilladapt.types import F64

log = logging.getLogger(__name__)

#: EEF-frame start offsets (x, y, z m; rotation vector rad) for asking an aligner again
REALIGN_OFFSETS = (
    (0.015, 0.0, 0.01, 0.0, 0.09, 0.0),
    (-0.015, 0.0, -0.01, 0.09, 0.0, 0.0),
    (0.0, 0.005, 0.015, -0.09, -0.09, 0.0),
)

#: ``min_confidence`` when none is given: a :class:`skilladapt.learning.confidence.ConfidenceModel` (calibrated
#: or its documented defaults) scores exactly 0.5 at its thresholds, so 0.5 refuses any alignment with
#: a signal beyond its calibrated threshold; aligners without a confidence model report 1.0 and pass.
DEFAULT_MIN_CONFIDENCE = 0.5


class GraspAdapter:
    """Owns one aligner per object, the skill-grasp alignments and the current deployment grasps.

    ``min_confidence``: alignments whose confidence is below it raise :class:`LowConfidenceError`
    (the alignment is still recorded in ``rejected_alignments`` for inspection) — 0 disables it.
    Default :data:`DEFAULT_MIN_CONFIDENCE` (0.5): a :class:`skilladapt.learning.confidence.ConfidenceModel` puts
    0.5 at its calibrated thresholds. A confidence that is not a finite number in [0, 1] (NaN, None, a
    string) is refused with :class:`skilladapt.safety.UntrustedCorrectionError`, never read as trusted.
    ``realign_attempts``: before refusing, ask the aligner again that many times from other EEF
    start poses (:data:`REALIGN_OFFSETS`; only aligners that declare
    :class:`~skilladapt.adaptation.aligner.RestartableAligner`: ``accepts_start_offset = True``);
    the most confident answer is kept. Every decision is logged with its confidence and signals.
    ``camera_reference``: a :class:`skilladapt.adaptation.camera_check.CameraReference` captured when the
    models were trained (default: the aligner's own ``camera_reference`` when its model carries a
    reference view); every alignment first checks the camera has not moved since, and raises
    :class:`skilladapt.adaptation.camera_check.CameraMovedError` if it has. ``camera_check=False`` turns that
    check off (a benchmark that scores the alignment alone; the check is scored apart).
    ``clock``: robot time for the corrections' ``created_at`` and age (default: ``robot.now`` of the
    robot last given to :meth:`deploy` / :meth:`record_skill_grasp`, else ``time.monotonic``).
    ``max_correction_age_s``: corrections older than this (robot time) are refused by :meth:`adapt`
    and every guarded route.
    ``grasp_families``: per object, what the gripper lets differ between two of its grasps
    (:class:`skilladapt.geometry.grasp_family.PlanarGrasps`: parallel jaws on a handle that does not
    roll); every alignment of that object, measured or given, is projected onto the family before it
    is recorded (``info["grasp_family"]``, and what it dropped in ``info["grasp_family_dropped_mm"]`` /
    ``["grasp_family_dropped_deg"]``). An object given None here has no family, whatever its models
    declare. Default: the family its aligner declares (``grasp_family``: the one declared with its
    models, ``skilladapt train --grasp-family``), else none.
    """

    def __init__(
        self,
        aligners: Mapping[str, Aligner] | None = None,
        *,
        min_confidence: float = DEFAULT_MIN_CONFIDENCE,
        realign_attempts: int = 0,
        camera_reference: Any | None = None,
        camera_check: bool = True,
        clock: Callable[[], float] | None = None,
        max_correction_age_s: float = DEFAULT_MAX_CORRECTION_AGE_S,
        grasp_families: Mapping[str, PlanarGrasps | None] | None = None,
    ) -> None:
        if realign_attempts < 0:
            raise InvalidInputError(f"realign_attempts must be >= 0; got {realign_attempts}")
        if isinstance(min_confidence, bool) or not isinstance(min_confidence, int | float):
            raise InvalidInputError(f"min_confidence must be a number in [0, 1]; got {min_confidence!r}")
        if not (math.isfinite(min_confidence) and 0.0 <= min_confidence <= 1.0):
            raise InvalidInputError(f"min_confidence must be a number in [0, 1]; got {min_confidence!r}")
        if not (math.isfinite(float(max_correction_age_s)) and float(max_correction_age_s) > 0):
            raise InvalidInputError(f"max_correction_age_s must be positive; got {max_correction_age_s!r}")
        if clock is not None and not callable(clock):
            raise InvalidInputError(f"clock must be a zero-argument callable (robot time); got {clock!r}")
        self.max_correction_age_s = float(max_correction_age_s)
        self.robot: Any = None  # the robot last used to align: its clock is the adapter's time
        self.realign_attempts = int(realign_attempts)
        self._aligners: dict[str, Aligner] = {}
        self._skills: dict[str, AlignmentRecord] = {}
        self._deployments: dict[str, AlignmentRecord] = {}
        self._grasp_counter: dict[str, int] = {}
        self.min_confidence = float(min_confidence)
        self.camera_reference = camera_reference
        self.camera_check = bool(camera_check)
        self._clock = clock
        self.rejected_alignments: list[Alignment] = []
        self._grasp_families: dict[str, PlanarGrasps | None] = {}  # the adapter's own declarations
        for name, aligner in (aligners or {}).items():
            self.add_object(name, aligner)
        if grasp_families is not None and not isinstance(grasp_families, Mapping):
            raise InvalidInputError(
                f"grasp_families must map object names to grasp families; got {type(grasp_families).__name__}"
            )
        for name, family in (grasp_families or {}).items():
            self.set_grasp_family(name, family)

    # ---------------------------------------------------------------- time
    def clock(self) -> float:
        """Robot time (s): the given ``clock``, else the last aligning robot's ``now()``, else monotonic."""
        if self._clock is not None:
            return float(self._clock())
        if self.robot is not None:
            return float(self.robot.now())
        return time.monotonic()

    def correction_bounds(self, obj: str) -> CorrectionBounds | None:
        """The range the object's aligner was trained on (its optional ``correction_bounds``)."""
        b = capabilities(self.aligner(obj)).correction_bounds
        if b is not None and not isinstance(b, CorrectionBounds):
            raise InvalidInputError(
                f"aligner of {obj!r} exposes correction_bounds of type {type(b).__name__}; expected CorrectionBounds"
            )
        return b

    # ---------------------------------------------------------------- objects
    def add_object(self, name: str, aligner: Aligner) -> None:
        """Register (or replace) the aligner of an object."""
        if not isinstance(name, str) or not name:
            raise InvalidInputError(f"object name must be a non-empty string; got {name!r}")
        if not (isinstance(aligner, Aligner) and callable(aligner.align)):
            raise InvalidInputError(
                f"aligner for {name!r} must implement align(robot, camera) -> Alignment; got {type(aligner).__name__}"
            )
        self._aligners[name] = aligner

    def set_grasp_family(self, obj: str, family: PlanarGrasps | None) -> None:
        """Declare the grasp family of a registered object, or with None declare that it has none
        (whatever its models declare): its later alignments are projected onto it (those recorded
        already are kept as they are). :meth:`use_model_grasp_family` undoes either."""
        self.aligner(obj)
        self._grasp_families[obj] = check_grasp_family(family, f"grasp family of {obj!r}")

    def use_model_grasp_family(self, obj: str) -> None:
        """Forget the adapter's own declaration for ``obj``: its aligner's ``grasp_family`` applies again."""
        self.aligner(obj)
        self._grasp_families.pop(obj, None)

    def grasp_family(self, obj: str) -> PlanarGrasps | None:
        """The family ``obj``'s alignments are projected onto: the adapter's own declaration if it has
        one, else the one its aligner declares (``grasp_family``), else None."""
        if obj in self._grasp_families:
            return self._grasp_families[obj]
        return check_grasp_family(
            capabilities(self.aligner(obj)).grasp_family, f"grasp_family declared by the aligner of {obj!r}"
        )

    def _in_family(self, obj: str, X: F64, info: Mapping[str, Any] | None) -> tuple[F64, dict[str, Any]]:
        """``X`` projected onto ``obj``'s grasp family (if one is declared), and the info saying what went."""
        return project_with_info(self.grasp_family(obj), X, info)

    def _as_recorded(self, obj: str, result: Alignment, rec: AlignmentRecord) -> Alignment:
        """The aligner's answer as the adapter recorded it (projected when ``obj`` has a grasp family)."""
        if self.grasp_family(obj) is None:
            return result
        return Alignment(rec.X_eef.copy(), result.confidence, dict(rec.info))

    @property
    def objects(self) -> tuple[str, ...]:
        return tuple(self._aligners)

    @property
    def skills(self) -> tuple[str, ...]:
        return tuple(self._skills)

    def aligner(self, obj: str) -> Aligner:
        try:
            return self._aligners[obj]
        except KeyError:
            known = ", ".join(sorted(self._aligners)) or "none"
            raise UnknownObjectError(f"unknown object {obj!r}; the adapter has aligners for: {known}") from None

    def skill_object(self, skill: str) -> str:
        return self._skill_record(skill).object

    # ---------------------------------------------------------------- alignments
    def _run_aligner(self, obj: str, robot: Robot, camera: Camera) -> Alignment:
        self.robot = robot
        aligner = self.aligner(obj)
        caps = capabilities(aligner)
        reference = self.camera_reference or caps.camera_reference
        if reference is not None and self.camera_check:
            if caps.reference_pose is not None:  # view the scene as the reference view did: the robot there
                robot.move_eef_to(caps.reference_pose)
            try:
                check = reference.check(camera)
            except LowConfidenceError:
                log.error("alignment of %s refused: the camera moved since collection", obj)
                raise
            log.info("camera check before aligning %s: %s", obj, check.describe())
        # a family-aware aligner searches within the family its answers will be projected onto
        within = caps.within(self.grasp_family(obj))
        result = self._checked(obj, aligner.align(robot, camera, **within))
        tried = [result]
        if result.confidence < self.min_confidence and self.realign_attempts and not caps.restartable:
            log.info("%s: its aligner does not declare accepts_start_offset: not asked again", obj)
        while result.confidence < self.min_confidence and caps.restartable and len(tried) <= self.realign_attempts:
            offset = REALIGN_OFFSETS[(len(tried) - 1) % len(REALIGN_OFFSETS)]
            log.warning(
                "alignment of %s not trusted (confidence %.3f < %.3f, flags %s): asking again from another EEF pose",
                obj,
                result.confidence,
                self.min_confidence,
                result.info.get("flags"),
            )
            again = self._checked(obj, aligner.align(robot, camera, start_offset=offset, **within))  # type: ignore[call-arg]
            tried.append(again)
            if again.confidence > result.confidence:
                result = again
        if result.confidence < self.min_confidence:
            self.rejected_alignments.extend(tried)
            log.warning(
                "alignment of %s refused: confidence %.3f < %.3f after %d attempt(s); signals %s, flags %s",
                obj,
                result.confidence,
                self.min_confidence,
                len(tried),
                result.info.get("signals"),
                result.info.get("flags"),
            )
            raise LowConfidenceError(
                f"alignment of {obj!r} has confidence {result.confidence:.3f}, below the adapter's "
                f"min_confidence {self.min_confidence:.3f} after {len(tried)} attempt(s) (flags: "
                f"{result.info.get('flags', 'n/a')}); nothing was adapted. Check the grasp, the view and "
                "the lighting, or align again from another EEF pose"
            )
        log.info(
            "alignment of %s accepted: confidence %.3f (min %.3f), signals %s",
            obj,
            result.confidence,
            self.min_confidence,
            result.info.get("signals"),
        )
        return result

    @staticmethod
    def _checked(obj: str, result: Any) -> Alignment:
        if not isinstance(result, Alignment):
            raise InvalidInputError(f"aligner for {obj!r} returned {type(result).__name__}; expected an Alignment")
        se3.check_rigid(result.X_eef, f"alignment of {obj!r}")
        check_confidence(result.confidence, 0.0, f"alignment of {obj!r}")  # NaN / None / "0.9": typed, never trusted
        return result

    def record_skill_grasp(self, skill: str, obj: str, robot: Robot, camera: Camera) -> Alignment:
        """Align the grasp the robot holds now as the skill grasp of ``skill`` (done once per skill)."""
        self.aligner(obj)  # fail fast on an unknown object, before moving the robot
        result = self._run_aligner(obj, robot, camera)
        self.set_skill_alignment(skill, obj, result.X_eef, confidence=result.confidence, info=result.info)
        return self._as_recorded(obj, result, self._skills[skill])

    def set_skill_alignment(
        self, skill: str, obj: str, S_X: ArrayLike, *, confidence: float = 1.0, info: Mapping[str, Any] | None = None
    ) -> None:
        """Record a known skill-grasp alignment ``S_X`` (e.g. computed elsewhere)."""
        if not isinstance(skill, str) or not skill:
            raise InvalidInputError(f"skill name must be a non-empty string; got {skill!r}")
        self.aligner(obj)
        X = se3.check_rigid(S_X, f"S_X of skill {skill!r}")
        conf = check_confidence(confidence, 0.0, f"skill alignment of {skill!r}")
        X, kept = self._in_family(obj, X, info)
        self._skills[skill] = AlignmentRecord(obj, X.copy(), conf, self.clock(), kept)
        log.info("skill %s: skill grasp of %s recorded", skill, obj)

    def deploy(self, obj: str, robot: Robot, camera: Camera) -> Alignment:
        """Align the deployment grasp of ``obj`` the robot holds now (once per new grasp)."""
        self.aligner(obj)
        result = self._run_aligner(obj, robot, camera)
        self.set_deployment_alignment(obj, result.X_eef, confidence=result.confidence, info=result.info)
        return self._as_recorded(obj, result, self._deployments[obj])

    def set_deployment_alignment(
        self, obj: str, D_X: ArrayLike, *, confidence: float = 1.0, info: Mapping[str, Any] | None = None
    ) -> int:
        """Record a known deployment-grasp alignment; returns the new grasp id of ``obj``."""
        self.aligner(obj)
        X = se3.check_rigid(D_X, f"D_X of object {obj!r}")
        conf = check_confidence(confidence, 0.0, f"deployment alignment of {obj!r}")
        X, kept = self._in_family(obj, X, info)
        gid = self._grasp_counter.get(obj, 0) + 1
        self._grasp_counter[obj] = gid
        self._deployments[obj] = AlignmentRecord(obj, X.copy(), conf, self.clock(), kept, gid)
        log.info("object %s: deployment grasp %d recorded", obj, gid)
        return gid

    def clear_deployment(self, obj: str) -> None:
        """Forget the deployment grasp of ``obj`` (the robot released it)."""
        self._deployments.pop(obj, None)

    def _skill_record(self, skill: str) -> AlignmentRecord:
        try:
            return self._skills[skill]
        except KeyError:
            known = ", ".join(sorted(self._skills)) or "none"
            raise NoSkillGraspError(
                f"no skill grasp recorded for skill {skill!r} (recorded: {known}); call "
                "record_skill_grasp(skill, object, robot, camera) while holding the skill grasp"
            ) from None

    def correction(self, skill: str) -> Correction:
        """The corrective transform of ``skill`` for the deployment grasp held now."""
        rec = self._skill_record(skill)
        dep = self._deployments.get(rec.object)
        if dep is None:
            raise NoSkillGraspError(
                f"no deployment grasp of {rec.object!r} recorded for skill {skill!r}; call "
                f"deploy({rec.object!r}, robot, camera) after the robot takes the object"
            )
        C = corrective_transform(rec.X_eef, dep.X_eef)
        return Correction(
            skill=skill,
            object=rec.object,
            C_eef=C,
            S_X=rec.X_eef.copy(),
            D_X=dep.X_eef.copy(),
            grasp_id=dep.grasp_id,
            confidence=combined_confidence(rec.confidence, dep.confidence),
            created_at=dep.created_at,
            min_confidence=self.min_confidence,
            bounds=self.correction_bounds(rec.object),
            max_age_s=self.max_correction_age_s,
            clock=self.clock,
        )

    # ---------------------------------------------------------------- rewriting
    def adapt(self, skill: str, recorded: Skill) -> Skill:
        """The recorded skill rewritten for the current deployment grasp, once the correction passes
        :meth:`Correction.check` (confidence, age in robot time, trained range)."""
        return adapt(recorded, self.correction(skill).check())

    def wrap_policy(
        self,
        policy: Callable[..., Any],
        skill: str,
        *,
        command: CommandKind = "pose",
        guard: Any = DEFAULT_GUARD,
    ) -> AdaptedPolicy:
        """Wrap a closed-loop policy ``policy(T_world_eef, *args, **kwargs) -> command``.

        The policy sees the virtual EEF ``T_world_eef · C⁻¹`` and its command (one, or a chunk
        with a leading dimension) is mapped back to the real EEF. ``guard``: the
        :class:`skilladapt.safety.CommandGuard` that checks every call (see :class:`AdaptedPolicy`);
        by default one at the aligning robot's cycle time; ``guard=None`` disables it (with a warning).
        """
        return AdaptedPolicy(policy, self, skill, command=command, guard=guard)

    def adapts(
        self, skill: str, *, command: CommandKind = "pose", guard: Any = DEFAULT_GUARD
    ) -> Callable[[Callable[..., Any]], AdaptedPolicy]:
        """Decorator form of :meth:`wrap_policy`::

        @adapter.adapts("hammer_nail", command="twist_eef")
        def policy(T_world_eef, obs): ...
        """

        def deco(fn: Callable[..., Any]) -> AdaptedPolicy:
            return self.wrap_policy(fn, skill, command=command, guard=guard)

        return deco

    # ---------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        return {
            "format": STATE_FORMAT,
            "objects": sorted(self._aligners),
            "skills": {k: v.to_json() for k, v in self._skills.items()},
            "deployments": {k: v.to_json() for k, v in self._deployments.items()},
            "grasp_counter": dict(self._grasp_counter),
        }

    def save(self, path: str | Path) -> Path:
        """Write the skill grasps and deployment grasps (not the aligners) as checksummed JSON
        (:mod:`skilladapt.adaptation.state`)."""
        return write_state(Path(path), self.state_dict())

    def load(self, path: str | Path) -> None:
        """Restore state written by :meth:`save`. Objects named in it must already have aligners."""
        skills, deps, counter = read_state(Path(path))
        for rec in [*skills.values(), *deps.values()]:
            self.aligner(rec.object)
        self._skills, self._deployments = skills, deps
        self._grasp_counter = counter
