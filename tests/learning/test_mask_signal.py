"""``ref_mask_miss`` compares the object with its reference view away from the gripper as each view
shows it: a right answer under another grasp (the fingers elsewhere on the object) reads near 0, a
wrong one does not, and the tool the EEF segmenter marks along with the fingers is still compared."""

from __future__ import annotations

import numpy as np
import pytest

from skilladapt.learning.align.servo import VisualServoAligner
from skilladapt.learning.ranges import Ranges
from skilladapt.protocols import Frame

N = 64


def _tool(shift_px: int = 0) -> np.ndarray:
    m = np.zeros((N, N), bool)
    m[24:40, 8 + shift_px : 56 + shift_px] = True
    return m


def _fingers(cols: slice) -> np.ndarray:
    m = np.zeros((N, N), bool)
    m[18:46, cols] = True
    return m


class _Masks:
    """A segmenter that answers a fixed mask, and the camera / robot / model stand-ins."""

    R_world_eef = np.eye(4)
    ranges = Ranges((0.05, 0.05, 0.05), (0.5, 0.5, 0.5))

    def __init__(self, mask: np.ndarray):
        self.mask = mask

    def predict(self, frame, mask=None):  # a segmenter's, and (with a mask) a model's
        return self.mask.copy() if mask is None else np.eye(4)

    def eef_pose(self):
        return np.eye(4)

    def capture(self):
        return Frame(rgb=np.zeros((N, N, 3), np.uint8), depth=None)


def _view(fingers: np.ndarray, shift_px: int = 0) -> tuple[_Masks, _Masks]:
    """(object segmenter, EEF segmenter) of a view: the fingers hide the tool where they lie, and the
    EEF segmenter marks the fingers with the tool they hold."""
    tool = _tool(shift_px)
    return _Masks(tool & ~fingers), _Masks(tool | fingers)


def _miss(live_fingers: np.ndarray, shift_px: int = 0, *, live_eef: bool = True) -> float:
    ref_fingers = _fingers(slice(10, 18))  # the reference grasp holds the tool near its left end
    ref_obj, ref_eef = _view(ref_fingers)
    obj, eef = _view(live_fingers, shift_px)
    aligner = VisualServoAligner(
        obj,  # type: ignore[arg-type]
        obj,  # type: ignore[arg-type]
        eef_reference_mask=ref_eef.mask,
        object_reference_mask=ref_obj.mask,
        eef_segmenter=eef if live_eef else None,  # type: ignore[arg-type]
    )
    return aligner.signals(obj, obj, np.eye(4), None)["ref_mask_miss"]  # type: ignore[arg-type]


def test_a_right_answer_under_another_grasp_reads_as_the_reference():
    assert _miss(_fingers(slice(10, 18))) == pytest.approx(0.0)  # the reference grasp itself
    moved = _fingers(slice(40, 48))  # another grasp: the fingers hide the other end
    assert _miss(moved) < 0.02
    # without the live view's gripper the part the fingers hide now reads as a miss
    assert _miss(moved, live_eef=False) > 0.1


def test_a_wrong_answer_reads_as_a_miss_though_the_eef_mask_covers_the_tool():
    # the EEF segmenter's mask covers the whole tool; excluding all of it would leave nothing to
    # compare. A tool 10 px off where it should sit is a miss.
    right = _miss(_fingers(slice(40, 48)))
    wrong = _miss(_fingers(slice(40, 48)), shift_px=10)
    assert wrong > 0.2 > right
