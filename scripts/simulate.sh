#!/usr/bin/env bash
# Run the paper's simulations (Section VII, scenarios A and B) without ROS 2.
#
#   bash scripts/simulate.sh [extra mgaxos-sim arguments]
#
# Needs only Python >= 3.10 with pip and venv (PYTHON=/path/to/python3 picks the interpreter).
# Creates .venv in the repo if missing, pip-installs the four Python packages (editable) plus
# matplotlib, pyyaml and rosbags, then runs
#   mgaxos-sim --scenario all --out results [extra arguments]
# from the repo root. Extra arguments are passed through and may override those defaults.
# Idempotent; works from any cwd.
set -euo pipefail

MGAXOS_ROOT="$(CDPATH='' cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
cd "$MGAXOS_ROOT"
# shellcheck source=scripts/_venv.sh
source "$MGAXOS_ROOT/scripts/_venv.sh"

mgaxos_ensure_venv
# siblings first: mgaxos_trajectory needs the other two at run time
mgaxos_pip_install simulate \
    -e "src/mgaxos_kinematics[fast]" \
    -e src/mgaxos_servo_sim \
    -e src/mgaxos_trajectory \
    matplotlib pyyaml rosbags
# then the proving ground, which needs all three, in a pip run of its own: it owns the
# mgaxos-campaign script, which a venv made before it was split off (mgaxos_trajectory's then)
# would lose to that older package's uninstall within one pip run
mgaxos_pip_install simulate-campaigns -e src/mgaxos_campaigns

# the defaults, unless the extra arguments give their own
defaults=(--scenario all --out results)
for arg in "$@"; do
    case "$arg" in
        --out|--out=*) defaults=(--scenario all) ;;
    esac
done
echo "== running: mgaxos-sim ${defaults[*]}${*:+ $*}"
"$MGAXOS_VENV/bin/mgaxos-sim" "${defaults[@]}" "$@"
# mgaxos-sim itself prints where the results are.
