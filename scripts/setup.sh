#!/usr/bin/env bash
# Sets mdfpyomo up from nothing on a Debian machine with Python >= 3.11, pip
# and git: the Debian packages for PyNumero's ASL build, the .venv with the
# package and its test extras, and PyNumero's ASL library.  Idempotent: every
# step is skipped when its result is already there.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=.venv
DEB_PACKAGES="libamplsolver-dev cmake g++"

"$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' || {
    echo "setup: Python >= 3.11 is needed (found $("$PYTHON" --version 2>&1))" >&2; exit 1; }

missing=""
for pkg in $DEB_PACKAGES; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing="$missing $pkg"
done
if [ -n "$missing" ]; then
    if [ "$(id -u)" = 0 ]; then
        echo "setup: installing Debian packages:$missing"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq $missing >/dev/null
    else
        echo "setup: missing Debian packages:$missing. Run:" >&2
        echo "    sudo apt-get update && sudo apt-get install -y$missing" >&2
        exit 1
    fi
fi

[ -x "$VENV/bin/python" ] || { echo "setup: creating $VENV"; "$PYTHON" -m venv "$VENV"; }

# Reinstall only when pyproject.toml changed since the last install.
stamp="$VENV/.mdfpyomo-installed"
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "setup: installing mdfpyomo and its dependencies into $VENV"
    "$VENV/bin/python" -m pip install -q --upgrade pip
    "$VENV/bin/python" -m pip install -q -e '.[test,mip]'
    echo "$want" > "$stamp"
fi

if ! "$VENV/bin/python" -c 'from pyomo.contrib.pynumero.asl import AmplInterface as A; import sys; sys.exit(0 if A.available() else 1)' 2>/dev/null; then
    echo "setup: building PyNumero's ASL library"
    "$VENV/bin/python" - <<'PY'
import glob, sys
from pyomo.contrib.pynumero.build import build_pynumero
lib = (glob.glob("/usr/lib/*/libamplsolver.so") or [None])[0]
if lib is None:
    sys.exit("setup: libamplsolver.so not found (package libamplsolver-dev)")
build_pynumero(["-DASL_INCLUDE_DIR=/usr/include/ampl-netlib-solvers",
                f"-DASL_LIBRARY={lib}", "-DBUILD_AMPLASL_IF_NEEDED=OFF"])
PY
    "$VENV/bin/python" -c 'from pyomo.contrib.pynumero.asl import AmplInterface as A; assert A.available(), "PyNumero ASL build failed"'
fi
echo "setup: ready"
