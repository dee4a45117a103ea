#!/usr/bin/env bash
# Run `colcon test` of a clean clone N times in a row and print the tally (issue 15).
#
#   bash scripts/colcon_test_loop.sh [--runs N] [--load K] [--keep DIR]
#
#   --runs N   colcon test runs (default 20)
#   --load K   K CPU-bound processes run beside the tests the whole time (default 0)
#   --keep DIR where the clone and the logs of failed runs go (default: a new temp directory)
#
# Needs ROS 2 Jazzy in /opt/ros/jazzy. The clone is of this repository's HEAD (commit first:
# uncommitted changes are not tested), built once with colcon, then tested N times; a run
# passes when `colcon test --return-code-on-test-failure` and `colcon test-result` both exit
# 0. The test results of failed runs are kept in DIR/failed-<i>/. DDS stays on loopback
# (scripts/env.sh). Exit status 0 when every run passed.
set -euo pipefail

ROOT="$(CDPATH='' cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
runs=20
load=0
keep=""
while [ $# -gt 0 ]; do
    case "$1" in
        --runs) runs="$2"; shift 2 ;;
        --load) load="$2"; shift 2 ;;
        --keep) keep="$2"; shift 2 ;;
        -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
        *) echo "colcon_test_loop.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
case "$runs$load" in
    *[!0-9]*) echo "colcon_test_loop.sh: --runs and --load take whole numbers" >&2; exit 2 ;;
esac
if [ "$runs" -lt 1 ]; then
    echo "colcon_test_loop.sh: --runs must be >= 1" >&2
    exit 2
fi
ROS_SETUP=/opt/ros/jazzy/setup.bash
if [ ! -f "$ROS_SETUP" ]; then
    echo "colcon_test_loop.sh: $ROS_SETUP not found: ROS 2 Jazzy is needed" >&2
    exit 2
fi

work="${keep:-$(mktemp -d /tmp/mgaxos-colcon-loop-XXXXXX)}"
mkdir -p "$work"
clone="$work/clone"
rm -rf "$clone"
git clone --quiet --no-hardlinks "$ROOT" "$clone"
echo "== clean clone of $(git -C "$clone" rev-parse --short HEAD) in $clone"

hogs=()
cleanup() {
    for pid in "${hogs[@]}"; do kill "$pid" 2>/dev/null || true; done
}
trap cleanup EXIT

cd "$clone"
export PATH="/usr/bin:$PATH"
set +u
# shellcheck disable=SC1090
source "$ROS_SETUP"
set -u
# shellcheck source=scripts/env.sh
source scripts/env.sh
if [ -f src/mgaxos_trajectory/web/package.json ]; then  # as .ci/run: the console's three.js
    (cd src/mgaxos_trajectory/web && npm ci --no-audit --no-fund >"$work/npm.log" 2>&1) || {
        echo "npm ci failed: see $work/npm.log" >&2
        exit 1
    }
fi
echo "== colcon build"
colcon build --event-handlers console_cohesion- >"$work/build.log" 2>&1 || {
    echo "colcon build failed: see $work/build.log" >&2
    exit 1
}

for _ in $(seq 1 "$load"); do
    python3 -c 'while True: pass' &
    hogs+=("$!")
done
echo "== $runs runs of colcon test; $load CPU-bound process(es) beside them; $(nproc) cores"

passed=0
failed=0
t_start=$(date +%s)
for i in $(seq 1 "$runs"); do
    t0=$(date +%s)
    set +e
    colcon test --return-code-on-test-failure >"$work/test-$i.log" 2>&1
    rc_test=$?
    colcon test-result >"$work/result-$i.log" 2>&1
    rc_result=$?
    set -e
    if [ "$rc_test" -eq 0 ] && [ "$rc_result" -eq 0 ]; then
        passed=$((passed + 1))
        verdict="passed"
        rm -f "$work/test-$i.log"
    else
        failed=$((failed + 1))
        verdict="FAILED (colcon test exit $rc_test, test-result exit $rc_result)"
        mkdir -p "$work/failed-$i"
        cp -rL log/latest_test "$work/failed-$i/log" 2>/dev/null || true
        colcon test-result --verbose >"$work/failed-$i/verbose.txt" 2>&1 || true
        mv "$work/test-$i.log" "$work/failed-$i/"
    fi
    echo "run $i/$runs: $verdict in $(( $(date +%s) - t0 )) s: $(tail -n 1 "$work/result-$i.log")"
done
echo "colcon test loop: $passed passed, $failed failed ($runs runs, load $load," \
     "$(( $(date +%s) - t_start )) s; logs in $work)"
[ "$failed" -eq 0 ]
