#!/usr/bin/env bash
# Set up a fresh machine: LIGGGHTS 3.8.0 from Debian (when missing and we are root), then this
# package with its dependencies into .venv/, from where the README's commands run
# (.venv/bin/harness, .venv/bin/python). Safe to run again.
#
# Where the package goes:
#   - a virtualenv or conda environment is active: into it (.venv becomes a link to it);
#   - otherwise: into the virtual environment .venv/, made with $PYTHON (default: python3 on
#     PATH, e.g. pyenv's or Debian's /usr/bin/python3). A venv sidesteps PEP 668's
#     "externally-managed-environment" refusal of a distribution's own Python.
# HARNESS_VENV names another folder than .venv.
set -euo pipefail
cd "$(dirname "$0")/.."

# apt_install PACKAGE WHY: install a Debian package when we are root and have apt-get.
apt_install() {
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing $1 from Debian ($2)" >&2
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$1"; } \
      >>/tmp/harness-apt.log 2>&1 && return 0
    echo "setup: could not install $1 (see /tmp/harness-apt.log)" >&2
  else
    echo "setup: $1 is not installed and cannot be installed here (not root or no apt-get)" >&2
  fi
  return 1
}

if ! command -v liggghts >/dev/null 2>&1; then
  apt_install liggghts "LIGGGHTS 3.8.0" || echo "setup: the harness will work from the shipped datasets" >&2
fi

VENV="${HARNESS_VENV:-.venv}"
ACTIVE="${VIRTUAL_ENV:-${CONDA_PREFIX:-}}"
if [ -n "$ACTIVE" ] && [ ! -d "$VENV" -o -L "$VENV" ]; then
  # an active environment is used as it is; .venv points at it so the README's commands find it
  if [ "$(cd "$ACTIVE" && pwd -P)" != "$(cd "$VENV" 2>/dev/null && pwd -P || true)" ]; then
    ln -sfn "$ACTIVE" "$VENV"
  fi
  echo "setup: installing into the active environment $ACTIVE ($VENV links to it)" >&2
elif [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "" >/dev/null 2>&1; then
  PY="${PYTHON:-python3}"
  command -v "$PY" >/dev/null 2>&1 || { echo "setup: $PY not found (set PYTHON to a Python >= 3.10)" >&2; exit 1; }
  if ! "$PY" -c "import ensurepip, venv" >/dev/null 2>&1; then
    # Debian and Ubuntu ship venv's pip bootstrap separately
    apt_install python3-venv "the venv module of $("$PY" -c 'import sys; print(sys.executable)')" || {
      echo "setup: $PY cannot make a virtual environment; install python3-venv or activate an environment" >&2
      exit 1
    }
  fi
  rm -rf "$VENV"
  echo "setup: making the virtual environment $VENV with $("$PY" -c 'import sys; print(sys.executable, sys.version.split()[0])')" >&2
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -e '.[test]'
# the interior point's numba-compiled cone kernels into numba's cache, once (~6-10 s): a process
# that switches to them (a sweep worker, a large packing) then loads them instead of compiling
"$VENV/bin/python" -c "from harness.inference.solvers.cones_compiled import compile_all; compile_all()" \
  || echo "setup: the cone kernels did not compile now; numba compiles them at their first use" >&2
echo "setup: done; run the harness as $VENV/bin/harness (or: source $VENV/bin/activate)" >&2
