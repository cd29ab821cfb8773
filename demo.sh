#!/usr/bin/env bash
# LocoStyle's main job on a fresh Debian 12 machine, in one command:
#   bash demo.sh            (options: --quick, --out DIR, --count N, --no-video, --threads N)
# 1. installs the Debian packages it needs when run as root (otherwise prints the one
#    sudo line to run and stops); 2. builds the native module (reused when up to date);
# 3. runs demo/main.py: bundled samples -> small style library (neutral + old, proud,
#    tired) -> training report -> a crowd of 12 in Blender: out/demo.blend, out/preview.png
#    (+ out/preview.mp4), out/report.png. A second run reuses what is built.
set -euo pipefail
cd "$(dirname "$0")"
PY=/usr/bin/python3

# The packages of .ci/run, plus python3-matplotlib for the report.
PACKAGES=(build-essential pkg-config clang libopenblas-dev python3-dev python3-numpy
          python3-pytest python3-setuptools blender python3-matplotlib libegl1 libegl-mesa0)

echo "== LocoStyle demo =="
if command -v dpkg-query >/dev/null 2>&1; then
    missing=()
    for p in "${PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
    done
    if ((${#missing[@]})); then
        if [[ $(id -u) -eq 0 ]]; then
            echo "-- installing Debian packages: ${missing[*]}"
            export DEBIAN_FRONTEND=noninteractive
            apt-get update -q
            apt-get install -y -q --no-install-recommends "${missing[@]}"
        else
            echo "LocoStyle needs Debian packages that are not installed. Run this, then 'bash demo.sh' again:"
            echo
            echo "    sudo apt-get install -y --no-install-recommends ${missing[*]}"
            echo
            exit 1
        fi
    else
        echo "-- Debian packages: all present"
    fi
else
    echo "-- no dpkg here (not Debian?): assuming ${PACKAGES[*]} are installed"
fi

# The native module: rebuilt only when a source is newer than the built library.
mkdir -p out/logs
SO=addon/locostyle/_native.abi3.so
if [[ ! -f $SO ]] || [[ -n $(find native/src native/include binding setup.py -newer "$SO" -print -quit) ]]; then
    echo "-- building the native module (log: out/logs/build.log) ..."
    if ! "$PY" setup.py build_ext --inplace > out/logs/build.log 2>&1; then
        tail -n 30 out/logs/build.log
        echo "ERROR: building the native module failed (full log: out/logs/build.log)"
        exit 1
    fi
else
    echo "-- native module: up to date ($SO)"
fi

exec "$PY" demo/main.py "$@"
