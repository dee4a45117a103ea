#!/usr/bin/env bash
# A throw-away environment OUTSIDE the repository in which the benchmark can time pink beside
# this project's control step (python -m mgaxos_kinematics.benchmark; docs/method.md):
#
#   bash scripts/bench_env.sh [PYTHON] [DIR]
#     PYTHON  interpreter to compare on (default: .venv/bin/python; /usr/bin/python3 for the
#             interpreter the ROS 2 nodes use)
#     DIR     where the environment goes (default: /tmp/mgaxos-bench-<name of PYTHON>)
#
# DIR is a venv of PYTHON that sees PYTHON's own packages (its numpy and numba stay the ones
# used: the pip constraints pin them) plus pink (PyPI pin-pink), daqp and pinocchio (pin).
# Neither pink nor pinocchio becomes a dependency of the project. Nothing of ROS is built.
# Then run, from the repository root, on PYTHON itself:
#   PYTHONPATH=src/mgaxos_kinematics PYTHON -m mgaxos_kinematics.benchmark --site DIR/lib/...
# (the last line of this script prints the exact command).
set -euo pipefail

ROOT="$(CDPATH='' cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
PYTHON="${1:-$ROOT/.venv/bin/python}"
NAME="$(basename "$(dirname "$(dirname "$PYTHON")")")-$(basename "$PYTHON")"
DIR="${2:-/tmp/mgaxos-bench-${NAME//[^A-Za-z0-9_.-]/_}}"
case "$DIR" in
    "$ROOT"|"$ROOT"/*) echo "error: $DIR is inside the repository" >&2; exit 2 ;;
esac
"$PYTHON" -c "import numpy" || { echo "error: $PYTHON has no numpy" >&2; exit 2; }

# A system interpreter's packages (Debian's numpy, numba) come with --system-site-packages;
# a venv's with a .pth line naming its site-packages (a plain path: its own .pth files, such
# as editable installs, are not run). Either way pip sees them and installs only what is
# missing, and the benchmark run on PYTHON with --site DIR/... finds pink's side there.
if "$PYTHON" -c 'import sys; sys.exit(sys.prefix == sys.base_prefix)'; then
    "$PYTHON" -m venv --clear "$DIR"
    OWN_SITE="$("$DIR/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
    "$PYTHON" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])' \
        > "$OWN_SITE/zz-mgaxos-bench-parent.pth"
else
    "$PYTHON" -m venv --clear --system-site-packages "$DIR"
    OWN_SITE="$("$DIR/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
fi

CONSTRAINTS="$DIR/constraints.txt"
"$PYTHON" - > "$CONSTRAINTS" <<'EOF'
import importlib.metadata as md
for name in ("numpy", "numba", "llvmlite", "scipy"):
    try:
        print(f"{name}=={md.version(name)}")
    except md.PackageNotFoundError:
        pass
EOF
echo "== bench_env: $DIR, keeping: $(tr '\n' ' ' < "$CONSTRAINTS")"
"$DIR/bin/python" -m pip install -q --disable-pip-version-check -c "$CONSTRAINTS" \
    pin-pink daqp pin
"$DIR/bin/python" - "$PYTHON" <<'EOF'
import subprocess
import sys

import numpy
import pink
import pinocchio

want = subprocess.run([sys.argv[1], "-c", "import numpy; print(numpy.__version__)"],
                      capture_output=True, text=True, check=True).stdout.strip()
print(f"== bench_env: numpy {numpy.__version__} (interpreter's own: {want}), "
      f"pink {pink.__version__}, pinocchio {pinocchio.__version__}")
if numpy.__version__ != want:
    sys.exit("error: the environment's numpy differs from the interpreter's")
EOF
echo "== bench_env: ready: PYTHONPATH=$ROOT/src/mgaxos_kinematics $PYTHON" \
     "-m mgaxos_kinematics.benchmark --site $OWN_SITE"
