"""Mutation test of the fuzz: removing any single validation (patched to a no-op, one at a time) must
make the fuzz report misses; with every check in place it reports none. Small fuzz counts: seconds."""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from skilladapt.integrations import fuzz

N = 320  # per route; round-robin over the generators, so every family appears


def _misses(routes: tuple[str, ...]) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sum(fuzz.ROUTES[r](N, 3).misses for r in routes)


def _none(*_a: Any, **_k: Any) -> None:
    return None


def _no_violations(*_a: Any, **_k: Any) -> list[tuple[str, str]]:
    return []


def _always(*_a: Any, **_k: Any) -> bool:
    return True


def _conf(value: Any, *_a: Any, **_k: Any) -> Any:
    return value


#: (what is removed, the attribute patched, its no-op, the routes whose fuzz must notice)
MUTATIONS: list[tuple[str, str, Callable[..., Any], tuple[str, ...]]] = [
    ("non-finite check", "skilladapt.safety.validation._check_finite", _none, ("guard_first", "guard_mid")),
    ("rigidity check", "skilladapt.safety.validation._check_rigid", _none, ("guard_first", "guard_mid")),
    ("magnitude check", "skilladapt.safety.validation._check_magnitude", _none, ("guard_first", "guard_mid")),
    ("rotation-vector angle check", "skilladapt.safety.validation._check_rotvec", _none, ("guard_first",)),
    ("frame check", "skilladapt.safety.validation._check_frame", _none, ("guard_first",)),
    ("shape check", "skilladapt.safety.validation._check_shape", _none, ("guard_first", "guard_mid")),
    ("correction age check", "skilladapt.safety.validation._check_age", _none, ("guard_first", "adapted_policy")),
    ("confidence check", "skilladapt.safety.validation.check_confidence", _conf, ("guard_first", "adapted_policy")),
    ("trained-range check", "skilladapt.safety.limits.CorrectionBounds.violation", _none, ("guard_first",)),
    ("first-command rule", "skilladapt.safety.guard.check_first_command", _none, ("guard_first",)),
    ("jump limit", "skilladapt.safety.guard.check_jump", _none, ("guard_mid",)),
    ("speed / acceleration / jerk limits", "skilladapt.safety.guard.violations", _no_violations, ("guard_mid",)),
    ("workspace box", "skilladapt.safety.guard.in_box", _always, ("guard_mid",)),
    ("stale-command timeout", "skilladapt.safety.guard.check_stale", _none, ("guard_mid",)),
    ("cycle-time check", "skilladapt.safety.guard.check_cycle", _none, ("guard_mid",)),
    ("tracking-error check", "skilladapt.safety.guard.check_tracking", _none, ("guard_mid",)),
    ("action entry check", "skilladapt.safety.actions._finite_entry", _none, ("lerobot_step",)),
    ("replay pre-flight jump check", "skilladapt.integrations.replay.preflight", _none, ("replay",)),
]


def test_with_every_check_the_fuzz_reports_no_miss() -> None:
    assert _misses(tuple(fuzz.ROUTES)) == 0


@pytest.mark.parametrize(("what", "target", "noop", "routes"), MUTATIONS, ids=[m[0] for m in MUTATIONS])
def test_removing_one_check_makes_the_fuzz_report_a_miss(
    monkeypatch: pytest.MonkeyPatch, what: str, target: str, noop: Callable[..., Any], routes: tuple[str, ...]
) -> None:
    monkeypatch.setattr(target, noop)
    assert _misses(routes) > 0, f"the fuzz did not notice the {what} was removed"


class _NoLock:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


@contextlib.contextmanager
def _unlocked(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.setattr("skilladapt.safety.guard.threading.RLock", _NoLock)
    yield


def test_removing_the_guard_lock_makes_the_thread_fuzz_report_over_limit_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    with _unlocked(monkeypatch):
        res = fuzz.run_concurrent(threads=8, per_thread=400)
    assert res["steps_over_limit"] > 0 or (res["emitted_after_halt"] or 0) > 0, res
