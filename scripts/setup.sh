#!/usr/bin/env bash
# Sets mdfpyomo up from nothing on a Debian machine with Python >= 3.11, pip
# and git: the Debian packages for PyNumero's ASL build and the Ipopt build,
# the venv with the package and its test extras, PyNumero's ASL library, and
# the Ipopt build: by default cyipopt compiled against the Ipopt 3.14.19 /
# MUMPS 5.8.2 inside the casadi wheel (docs/speed.md, "Ipopt options and
# builds"; casadi then also evaluates the kept NLPs, mdfpyomo.casadi_nlp),
# falling back to cyipopt-wheels (Ipopt 3.14.11, MUMPS 5.5.1, about 2x the
# NMPC step) where that build cannot run.  Idempotent: every step is skipped
# when its result is already there.
#
# Environment:
#   PYTHON       the Python that creates the venv (default python3)
#   VENV         the venv (default .venv, relative to the repository)
#   IPOPT_BUILD  casadi (default): build cyipopt against casadi's Ipopt, and
#                fall back to cyipopt-wheels if that cannot be done;
#                wheels: cyipopt-wheels (what a plain `pip install .` gives)
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}
VENV=${VENV:-.venv}
IPOPT_BUILD=${IPOPT_BUILD:-casadi}
# PyNumero's ASL build needs these; without them nothing solves
ASL_PACKAGES="libamplsolver-dev cmake g++"
# only the fast Ipopt build needs these (gcc comes with g++), and the Python
# headers where the Python is Debian's; without them the set-up falls back to
# cyipopt-wheels
BUILD_PACKAGES="pkg-config"
# the cyipopt sdist built against casadi's Ipopt (1.7.0: the release whose
# extension module lies inside the cyipopt package, so that the rpath
# $ORIGIN/../casadi below finds the casadi package folder)
CYIPOPT_VERSION=1.7.0

case "$IPOPT_BUILD" in
    casadi) EXTRAS="test,mip,ipopt-casadi" ;;
    wheels) EXTRAS="test,mip" ;;
    *) echo "setup: IPOPT_BUILD must be casadi or wheels (got '$IPOPT_BUILD')" >&2; exit 1 ;;
esac

# One set-up of a venv at a time (`make test` of two sessions at once would
# run two pips in the same venv)
if command -v flock >/dev/null; then
    lock="${TMPDIR:-/tmp}/mdfpyomo-setup-$(realpath -m "$VENV" | sha256sum | cut -c1-16).lock"
    exec 9>"$lock"
    flock 9
fi

"$PYTHON" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' || {
    echo "setup: Python >= 3.11 is needed (found $("$PYTHON" --version 2>&1))" >&2; exit 1; }

# Debian's Python keeps Python.h in python3.X-dev; a Python built elsewhere
# (pyenv, say) has its headers, or the build falls back with a warning
if [ "$IPOPT_BUILD" = casadi ]; then
    py_include=$("$PYTHON" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
    case "$py_include" in
        /usr/include/*) [ -f "$py_include/Python.h" ] || BUILD_PACKAGES="$BUILD_PACKAGES $("$PYTHON" -c 'import sys; print("python%d.%d-dev" % sys.version_info[:2])')" ;;
    esac
fi

missing_debian() {
    local out="" pkg
    for pkg in "$@"; do
        dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || out="$out $pkg"
    done
    echo "$out"
}
missing=$(missing_debian $ASL_PACKAGES)
missing_build=""
[ "$IPOPT_BUILD" = casadi ] && missing_build=$(missing_debian $BUILD_PACKAGES)
if [ -n "$missing$missing_build" ] && [ "$(id -u)" = 0 ]; then
    echo "setup: installing Debian packages:$missing$missing_build"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq $missing $missing_build >/dev/null
    missing="" missing_build=""
fi
if [ -n "$missing" ]; then
    echo "setup: missing Debian packages:$missing$missing_build. Run:" >&2
    echo "    sudo apt-get update && sudo apt-get install -y$missing$missing_build" >&2
    exit 1
fi

[ -x "$VENV/bin/python" ] || { echo "setup: creating $VENV"; "$PYTHON" -m venv "$VENV"; }
PY="$VENV/bin/python"

# Reinstall only when pyproject.toml or the extras changed since the last install.
stamp="$VENV/.mdfpyomo-installed"
want="$(sha256sum pyproject.toml | cut -d' ' -f1) $EXTRAS"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "setup: installing mdfpyomo and its dependencies into $VENV"
    "$PY" -m pip install -q --upgrade pip
    "$PY" -m pip install -q -e ".[$EXTRAS]"
    echo "$want" > "$stamp"
fi

if ! "$PY" -c 'from pyomo.contrib.pynumero.asl import AmplInterface as A; import sys; sys.exit(0 if A.available() else 1)' 2>/dev/null; then
    echo "setup: building PyNumero's ASL library"
    "$PY" - <<'PY'
import glob, sys
from pyomo.contrib.pynumero.build import build_pynumero
lib = (glob.glob("/usr/lib/*/libamplsolver.so") or [None])[0]
if lib is None:
    sys.exit("setup: libamplsolver.so not found (package libamplsolver-dev)")
build_pynumero(["-DASL_INCLUDE_DIR=/usr/include/ampl-netlib-solvers",
                f"-DASL_LIBRARY={lib}", "-DBUILD_AMPLASL_IF_NEEDED=OFF"])
PY
    "$PY" -c 'from pyomo.contrib.pynumero.asl import AmplInterface as A; assert A.available(), "PyNumero ASL build failed"'
fi

# ---------------------------------------------------------------- Ipopt build
# The cyipopt module comes from one of two distributions: cyipopt-wheels (the
# package's dependency, what a plain `pip install .` gives) or cyipopt built
# here against casadi's libipopt.  Both own the same files, so exactly one
# may be installed: a later `pip install -e .` puts cyipopt-wheels back, and
# the next run of this script swaps the saved build in again (no rebuild).

# "<libipopt the cyipopt module loads>|<cyipopt-wheels installed>|<cyipopt installed>"
probe() {
    "$PY" - <<'PY' 2>/dev/null || echo "none|0|0"
import re
from importlib import metadata

def installed(name):
    try:
        metadata.version(name)
        return "1"
    except metadata.PackageNotFoundError:
        return "0"

lib = "none"
try:
    import cyipopt  # noqa: F401  (loads libipopt)
    for line in open("/proc/self/maps"):
        if re.search(r"/libipopt[^/]*\.so", line):
            lib = line.split()[-1]
            break
except Exception:
    lib = "broken"
print(f"{lib}|{installed('cyipopt-wheels')}|{installed('cyipopt')}")
PY
}

# cyipopt-wheels alone, as pyproject.toml requires it
use_wheels() {
    IFS='|' read -r lib wheels sdist <<< "$(probe)"
    if [ "$wheels" = 1 ] && [ "$sdist" = 0 ] && [ "$lib" != broken ] && [ "$lib" != none ]; then
        return 0
    fi
    local req
    req=$("$PY" -c 'from importlib.metadata import requires; print(next(r for r in requires("mdfpyomo") if r.startswith("cyipopt-wheels")))')
    "$PY" -m pip uninstall -q -y cyipopt cyipopt-wheels >/dev/null 2>&1 || true
    "$PY" -m pip install -q --no-deps "$req"
}

fall_back() {
    echo "setup: WARNING: $1" >&2
    echo "setup: WARNING: using cyipopt-wheels (Ipopt 3.14.11, MUMPS 5.5.1), the slower build:" \
         "about 2x the NMPC step time (docs/speed.md); \`mdfpyomo doctor\` names the build loaded" >&2
    use_wheels
}

fast_ipopt() {
    local casadi_dir casadi_version key build_stamp wheel_dir whl log lib wheels sdist
    casadi_dir=$("$PY" -c 'import importlib.util as u; s = u.find_spec("casadi"); print(s.submodule_search_locations[0])' 2>/dev/null) \
        || { fall_back "casadi is not installed in $VENV"; return; }
    casadi_dir=$(realpath "$casadi_dir")  # /proc/self/maps names real paths
    casadi_version=$("$PY" -c 'from importlib.metadata import version; print(version("casadi"))')
    key="cyipopt $CYIPOPT_VERSION against casadi $casadi_version, $("$PY" -c 'import sys; print(sys.version.split()[0])')"
    build_stamp="$VENV/.mdfpyomo-ipopt-casadi"
    # absolute: pip builds in a temporary folder, where PKG_CONFIG_PATH must still point
    wheel_dir="$(realpath "$VENV")/.cyipopt-casadi"
    log="$wheel_dir/build.log"

    IFS='|' read -r lib wheels sdist <<< "$(probe)"
    if [ -f "$build_stamp" ] && [ "$(cat "$build_stamp")" = "$key" ] && [ "$wheels" = 0 ] \
            && [ "$sdist" = 1 ] && [ "${lib#"$casadi_dir"/}" != "$lib" ]; then
        return 0  # built, installed and loading casadi's libipopt
    fi
    if [ -f "$build_stamp" ] && [ "$(cat "$build_stamp")" = "failed: $key" ]; then
        fall_back "the build of $key failed before (log: $log; delete $build_stamp to retry)"
        return
    fi
    whl=""
    if [ -f "$build_stamp" ] && [ "$(cat "$build_stamp")" = "$key" ]; then
        whl=$(ls "$wheel_dir"/cyipopt-"$CYIPOPT_VERSION"-*.whl 2>/dev/null | head -n 1 || true)
    fi
    if [ -z "$whl" ]; then
        [ -z "$missing_build" ] || { fall_back "missing Debian packages for the build:$missing_build (sudo apt-get install -y$missing_build)"; return; }
        command -v gcc >/dev/null || { fall_back "no C compiler (gcc) for the build"; return; }
        "$PY" -c 'import os, sys, sysconfig; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' \
            || { fall_back "the Python headers (Python.h) are missing for the build (Debian: python3-dev)"; return; }
        echo "setup: building $key (about a minute)"
        rm -rf "$wheel_dir"
        mkdir -p "$wheel_dir/pkgconfig"
        # the wheel ships libipopt.so and Ipopt's C headers, but its own .pc
        # file points at the wheel's build machine
        cat > "$wheel_dir/pkgconfig/ipopt.pc" <<EOF
prefix=$casadi_dir
libdir=\${prefix}
includedir=\${prefix}/include/coin-or

Name: Ipopt
Description: the Ipopt inside the casadi $casadi_version wheel
Version: $(sed -n 's/^Version: *//p' "$casadi_dir/pkgconfig/ipopt.pc" 2>/dev/null || echo unknown)
Cflags: -I\${includedir}
Libs: -L\${libdir} -lipopt
EOF
        # The rpath goes in LDFLAGS, relative to the extension module
        # (site-packages/cyipopt/), so the build does not depend on where
        # the venv lies; cyipopt's setup.py would put a pkg-config rpath
        # among the compile flags only.  --no-cache-dir: pip's wheel cache
        # may hold a cyipopt built against another Ipopt.
        if ! PKG_CONFIG_PATH="$wheel_dir/pkgconfig" LDFLAGS='-Wl,-rpath,$ORIGIN/../casadi' \
                "$PY" -m pip wheel -q --no-cache-dir --no-deps --no-binary cyipopt \
                "cyipopt==$CYIPOPT_VERSION" -w "$wheel_dir" > "$log" 2>&1; then
            echo "failed: $key" > "$build_stamp"
            fall_back "the build of $key failed (log: $log)"
            return
        fi
        whl=$(ls "$wheel_dir"/cyipopt-"$CYIPOPT_VERSION"-*.whl | head -n 1)
    fi
    "$PY" -m pip uninstall -q -y cyipopt-wheels cyipopt >/dev/null 2>&1 || true
    "$PY" -m pip install -q --no-deps --force-reinstall "$whl"
    IFS='|' read -r lib wheels sdist <<< "$(probe)"
    if [ "${lib#"$casadi_dir"/}" = "$lib" ]; then
        echo "failed: $key" > "$build_stamp"
        fall_back "the cyipopt built against casadi's Ipopt loads '$lib', not $casadi_dir/libipopt"
        return
    fi
    echo "$key" > "$build_stamp"
    echo "setup: cyipopt $CYIPOPT_VERSION uses $lib"
}

if [ "$IPOPT_BUILD" = casadi ]; then
    fast_ipopt
else
    use_wheels
fi
echo "setup: ready"
