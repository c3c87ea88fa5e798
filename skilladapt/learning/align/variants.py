"""The servo variants as str-Enums (no torch: read by the bundle, the CLI and the reports).

Also importable from :mod:`skilladapt.learning.align.servo`, the aligner they describe.
"""

from __future__ import annotations

from enum import StrEnum


class ServoModels(StrEnum):
    """Which models a :class:`VisualServoAligner` servos with: f alone, or f then g (the value is
    what calibration records as ``servo_models`` and compares; a str, so ``"f->g"`` still equals it)."""

    F = "f"
    F_G = "f->g"


class ServoVariant(StrEnum):
    """The alignment variants the accuracy benchmarks compare (docs/design.md): no correction, one
    shot of f, the servo with f alone, the full servo (f then g, eq. 9). The values are the labels
    cached results and reports carry; a str-Enum, so it equals (and hashes as) its string."""

    NONE = "none"
    SINGLE_SHOT_F = "single-shot f"
    F_ONLY = "f-only servo"
    F_G = "f->g servo"

    @staticmethod
    def of(models: ServoModels | str) -> ServoVariant:
        """The servo variant that runs ``models`` (f -> f-only servo, f->g -> f->g servo)."""
        return ServoVariant.F_G if ServoModels(models) is ServoModels.F_G else ServoVariant.F_ONLY
