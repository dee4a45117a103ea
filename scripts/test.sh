#!/usr/bin/env bash
# Lint and test the project without ROS 2 (the README's test command).
#
#   bash scripts/test.sh [extra pytest arguments]
#   MGAXOS_SLOW=1 bash scripts/test.sh     # also the slow cases (what .ci/run does)
#
# Needs only Python >= 3.10 with pip and venv (PYTHON=/path/to/python3 picks the interpreter).
# Creates .venv in the repo if missing, pip-installs the four Python packages (editable, with
# their [test] extras) plus pytest, hypothesis, ruff, rosbags, matplotlib and pyyaml, then runs
#   ruff check .
#   python -m pytest tests -m "not slow" [extra arguments]     (without -m when MGAXOS_SLOW=1)
# from the repo root. Extra arguments come after the marker filter, so an -m of their own
# replaces it. Both always run; the exit status is non-zero if either fails, and pytest's "no
# tests collected" (exit 5) counts as a failure. Idempotent; works from any cwd.
set -euo pipefail

MGAXOS_ROOT="$(CDPATH='' cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
cd "$MGAXOS_ROOT"
# shellcheck source=scripts/_venv.sh
source "$MGAXOS_ROOT/scripts/_venv.sh"

mgaxos_ensure_venv
# siblings first: mgaxos_trajectory needs the other two at run time
mgaxos_pip_install test \
    -e "src/mgaxos_kinematics[test,fast]" \
    -e "src/mgaxos_servo_sim[test]" \
    -e "src/mgaxos_trajectory[test]" \
    pytest hypothesis "ruff==0.17.*" rosbags matplotlib pyyaml
# then the proving ground, which needs all three, in a pip run of its own: it owns the
# mgaxos-campaign script, which a venv made before it was split off (mgaxos_trajectory's then)
# would lose to that older package's uninstall within one pip run
mgaxos_pip_install test-campaigns -e "src/mgaxos_campaigns[test]"

failed=()

echo "== ruff check ."
if ! "$MGAXOS_VENV/bin/ruff" check .; then
    failed+=("ruff")
fi

select=()
if [ "${MGAXOS_SLOW:-0}" != 1 ]; then
    select=(-m "not slow")
    echo "== python -m pytest tests -m \"not slow\"${*:+ $*}  (MGAXOS_SLOW=1: the slow cases too)"
else
    echo "== python -m pytest tests${*:+ $*}  (MGAXOS_SLOW=1: slow cases included)"
fi
# headless plotting in tests
export MPLBACKEND="${MPLBACKEND:-Agg}"
set +e
"$MGAXOS_VENV_PY" -m pytest tests ${select[@]+"${select[@]}"} "$@"
rc=$?
set -e
case "$rc" in
    0) ;;
    5) echo "error: pytest collected no tests (exit 5): treated as a failure" >&2
       failed+=("pytest (no tests collected)") ;;
    *) failed+=("pytest (exit $rc)") ;;
esac

if [ "${#failed[@]}" -gt 0 ]; then
    echo "== scripts/test.sh: FAILED: ${failed[*]}" >&2
    exit 1
fi
echo "== scripts/test.sh: ruff and pytest passed"
