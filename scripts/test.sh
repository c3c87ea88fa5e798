#!/usr/bin/env bash
# The whole test suite, from a fresh machine: set-up, lint, type check, the main tests, then the
# LeRobot tests in their own virtual environment (lerobot 0.6: Python 3.12, torch<2.12).
# Usage: bash scripts/test.sh [extra pytest args for the main suite]
set -uo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
export MUJOCO_GL=${MUJOCO_GL:-egl}
export PYTHONHASHSEED=0
OUT=${SKILLADAPT_TEST_OUT:-$ROOT/.test-results}
mkdir -p "$OUT"
rm -f "$OUT"/*.xml
fail=0

bash scripts/setup.sh || exit 1
PY=$ROOT/.venv/bin/python

echo "== ruff"
"$PY" -m ruff check . || fail=1
echo "== mypy (every package)"
"$PY" -m mypy || fail=1

echo "== pytest (main suite)"
"$PY" -m pytest -q -p no:cacheprovider --junitxml="$OUT/main.xml" "$@" || { rc=$?; fail=1; echo "main suite: pytest exited $rc"; }

echo "== pytest (LeRobot integration, separate venv)"
if LPY=$(bash scripts/lerobot_env.sh | tail -n1) && [ -x "$LPY" ]; then
  "$LPY" -m pytest -q -p no:cacheprovider tests/lerobot --junitxml="$OUT/lerobot.xml" \
    || { rc=$?; fail=1; echo "LeRobot suite: pytest exited $rc"; }
else
  echo "could not build the LeRobot venv" >&2
  fail=1
fi

# One closing line over both runs; a suite that wrote no results (its pytest died) is named.
"$PY" - "$OUT" main lerobot <<'PYEOF' || fail=1
import sys, pathlib, xml.etree.ElementTree as ET
tot = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
out, suites_expected = pathlib.Path(sys.argv[1]), sys.argv[2:]
missing = [s for s in suites_expected if not (out / f"{s}.xml").is_file()]
for s in missing:
    print(f"suite {s!r} wrote no results: its pytest died before its summary (see its output above)")
for f in sorted(out.glob("*.xml")):
    root = ET.parse(f).getroot()
    suites = [root] if root.tag == "testsuite" else list(root)
    for s in suites:
        for k in tot:
            tot[k] += int(s.get(k, 0))
failed = tot["failures"] + tot["errors"]
passed = tot["tests"] - failed - tot["skipped"]
print(f"total: {passed} passed, {failed} failed, {tot['skipped']} skipped"
      + (f", {len(missing)} suite(s) without results: {', '.join(missing)}" if missing else ""))
sys.exit(1 if failed or missing or passed == 0 else 0)
PYEOF
exit $fail
