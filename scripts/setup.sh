#!/usr/bin/env bash
# Set up a fresh machine: LIGGGHTS 3.8.0 from Debian (when missing and we are root),
# then this package with its dependencies. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v liggghts >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing LIGGGHTS from Debian (liggghts)" >&2
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends liggghts; } \
      >/tmp/harness-apt.log 2>&1 || echo "setup: could not install liggghts (see /tmp/harness-apt.log); the harness will work from the shipped datasets" >&2
  else
    echo "setup: liggghts is not installed and cannot be installed here (not root or no apt-get); the harness will work from the shipped datasets" >&2
  fi
fi
python3 -m pip install --quiet --disable-pip-version-check -e '.[test]'
