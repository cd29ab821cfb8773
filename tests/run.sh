#!/usr/bin/env bash
# The whole LocoStyle test suite: C unit tests, the Python module (pytest) and
# the tests that run inside a headless Blender (driven from pytest).
# Uses /usr/bin/python3, the Python that Debian's Blender embeds.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${LOCOSTYLE_PYTHON:-/usr/bin/python3}

echo "== native unit tests =="
make -s -C native test

echo "== build the Python module =="
"$PY" setup.py -q build_ext --inplace >/dev/null

echo "== pytest (Python core and Blender) =="
"$PY" -m pytest -q -rs -p no:cacheprovider tests "$@"
