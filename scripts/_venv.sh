# shellcheck shell=bash
# Helpers shared by scripts/simulate.sh and scripts/test.sh (sourced, not run).
#
#   mgaxos_ensure_venv            create $MGAXOS_VENV if missing or unusable
#   mgaxos_pip_install NAME ARGS  `pip install ARGS` into it, skipped when nothing changed
#
# The caller sets MGAXOS_ROOT (repo root) before sourcing. Interpreter for a new venv:
# ${PYTHON:-python3}, which must be Python >= 3.10 with the venv module. `rm -rf .venv`
# starts from scratch.

MGAXOS_VENV="$MGAXOS_ROOT/.venv"
MGAXOS_VENV_PY="$MGAXOS_VENV/bin/python"

_mgaxos_py_ok() {
    "$1" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else 1)' >/dev/null 2>&1
}

mgaxos_ensure_venv() {
    if [ -x "$MGAXOS_VENV_PY" ] && _mgaxos_py_ok "$MGAXOS_VENV_PY" \
        && "$MGAXOS_VENV_PY" -m pip --version >/dev/null 2>&1; then
        return 0
    fi
    local py="${PYTHON:-python3}"
    if ! command -v "$py" >/dev/null 2>&1; then
        echo "error: '$py' not found; install Python >= 3.10 or set PYTHON=/path/to/python3" >&2
        return 1
    fi
    if ! _mgaxos_py_ok "$py"; then
        echo "error: '$py' is $("$py" -V 2>&1); Python >= 3.10 is required (set PYTHON=...)" >&2
        return 1
    fi
    if [ -e "$MGAXOS_VENV" ]; then
        echo "== $MGAXOS_VENV is unusable; recreating it"
        rm -rf "$MGAXOS_VENV"
    fi
    echo "== creating $MGAXOS_VENV with $("$py" -V 2>&1) ($(command -v "$py"))"
    if ! "$py" -m venv "$MGAXOS_VENV"; then
        echo "error: '$py -m venv' failed (Debian/Ubuntu: apt-get install python3-venv)" >&2
        rm -rf "$MGAXOS_VENV"
        return 1
    fi
    # keep colcon (run from the repo root) from crawling the venv for packages
    : > "$MGAXOS_VENV/COLCON_IGNORE"
}

# Hash of everything that decides what an install puts into the venv: the pip arguments, the
# repo location (editable installs point at it) and each package's packaging files.
_mgaxos_install_hash() {
    "$MGAXOS_VENV_PY" - "$MGAXOS_ROOT" "$@" <<'PY'
import hashlib
import pathlib
import sys

root = pathlib.Path(sys.argv[1])
h = hashlib.sha256()
for arg in sys.argv[1:]:
    h.update(arg.encode() + b"\0")
for pattern in ("setup.py", "setup.cfg", "pyproject.toml", "package.xml"):
    for path in sorted(root.glob("src/*/" + pattern)):
        h.update(str(path).encode() + b"\0" + path.read_bytes() + b"\0")
print(h.hexdigest())
PY
}

mgaxos_pip_install() {
    local name="$1"
    shift
    local stamp="$MGAXOS_VENV/.mgaxos-install-$name"
    local want
    want="$(_mgaxos_install_hash "$@")"
    if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
        echo "== $name: packages already installed in $MGAXOS_VENV (unchanged)"
        return 0
    fi
    echo "== $name: installing into $MGAXOS_VENV: $*"
    echo "   pip downloads (or takes from its cache) and builds them: about 1 min on first use," \
         "its steps follow; skipped next time while the packaging files are unchanged"
    rm -f "$stamp"
    local log="$MGAXOS_VENV/.mgaxos-pip-$name.log"
    local rc
    set +e
    "$MGAXOS_VENV_PY" -m pip install --disable-pip-version-check --progress-bar off "$@" 2>&1 \
        | tee "$log" | _mgaxos_pip_progress
    rc="${PIPESTATUS[0]}"
    set -e
    if [ "$rc" -ne 0 ]; then
        echo "error: pip install failed (exit $rc); the end of its log ($log):" >&2
        tail -n 30 "$log" >&2
        return 1
    fi
    printf '%s\n' "$want" > "$stamp"
}

# pip's progress, one line per step that takes time (the full output is in the log).
_mgaxos_pip_progress() {
    local line
    while IFS= read -r line; do
        case "$line" in
            Collecting*|Obtaining*|Building*|"Installing collected"*|"Successfully installed"*)
                echo "   pip: $line" ;;
        esac
    done
}
