"""One exception hierarchy for the whole SDK.

Every error says what was wrong and what was expected. Catch :class:`SkillAdaptError` to catch
them all; the subclasses also derive from the matching builtin (``ValueError``, ``KeyError``,
``RuntimeError``) so generic handlers keep working.
"""

from __future__ import annotations


class SkillAdaptError(Exception):
    """Base class of every error raised by skilladapt."""


class InvalidTransformError(SkillAdaptError, ValueError):
    """A matrix that should be a rigid transform (SE(3)) is not one, or is not finite."""


class ShapeError(SkillAdaptError, ValueError):
    """An array has the wrong shape or dtype."""


class InvalidInputError(SkillAdaptError, ValueError):
    """A value is outside what the function accepts (range, type, layout)."""


class UnknownObjectError(SkillAdaptError, KeyError):
    """An object, skill or deployment name that the adapter does not know."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class NoSkillGraspError(SkillAdaptError, RuntimeError):
    """Adaptation was asked for before the skill grasp (or deployment grasp) was recorded."""


class CorruptStateError(SkillAdaptError, ValueError):
    """A saved file (adapter state, dataset chunk, model) is unreadable, corrupt or mismatched."""


class UnreachablePoseError(SkillAdaptError, RuntimeError):
    """The robot cannot reach a commanded end-effector pose."""


class AlignmentError(SkillAdaptError, RuntimeError):
    """An aligner could not produce an alignment (diverged, timed out, lost the object)."""


class UnsafeCommandError(SkillAdaptError, RuntimeError):
    """A command was refused by the motion-safety layer; nothing was sent to the robot."""


class LowConfidenceError(SkillAdaptError, RuntimeError):
    """An alignment is not trusted enough to rewrite a skill with it."""


class SegmentationQualityError(SkillAdaptError, RuntimeError):
    """Self-supervised segmentation came out too poor to train an alignment network on."""


class UnsafeFileError(CorruptStateError):
    """A file named by a manifest leads outside its directory, is not a regular file (a FIFO, a
    directory, a device) or exceeds its size cap; it was not opened (or not read)."""
