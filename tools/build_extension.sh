#!/usr/bin/env bash
# Build the LocoStyle extension zip for Blender 4.2+ (with the native module inside).
#
#   bash tools/build_extension.sh [--out DIR] [--blender BLENDER]
#
# 1. builds the native module (addon/locostyle/_native.abi3.so, CPython 3.11+ abi3) with
#    the Python that Blender embeds on Debian (/usr/bin/python3; $LOCOSTYLE_PYTHON overrides);
# 2. copies the add-on into a clean staging folder (no caches, no temporary files);
# 3. `blender --command extension validate` on the manifest, then
#    `blender --command extension build` writes DIR/locostyle-VERSION.zip (default DIR: dist/),
#    which is validated again.
# Install it with `blender --command extension install-file -r user_default -e ZIP`, or in
# Edit > Preferences > Get Extensions > Install from Disk (or drag the zip into Blender).
# Needs Blender 4.2 or newer (Debian 12's Blender 3.4 has no extension system: run it in the
# Debian 13 chroot, `LOCOSTYLE_CHROOT_OUT=$PWD/dist .ci/blender_chroot.sh trixie run
# bash tools/build_extension.sh --out /work/out`).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=dist
BLENDER=${BLENDER:-blender}
PY=${LOCOSTYLE_PYTHON:-/usr/bin/python3}
while (($#)); do
    case $1 in
        --out) OUT=$2; shift 2 ;;
        --blender) BLENDER=$2; shift 2 ;;
        -h|--help) sed -n '2,16p' "$0"; exit 0 ;;
        *) echo "build_extension: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done
command -v "$BLENDER" >/dev/null || { echo "build_extension: no Blender at '$BLENDER'" >&2; exit 1; }
version=$("$BLENDER" --version 2>/dev/null | awk '/^Blender / {print $2; exit}')
major=${version%%.*}; minor=${version#*.}; minor=${minor%%.*}
if [[ -z $version ]] || ((major < 4 || (major == 4 && minor < 2))); then
    echo "build_extension: Blender ${version:-?} has no extension system (4.2+ needed)." >&2
    echo "  On Debian 12: LOCOSTYLE_CHROOT_OUT=\$PWD/dist .ci/blender_chroot.sh trixie run bash tools/build_extension.sh --out /work/out" >&2
    exit 1
fi

echo "-- native module"
"$PY" setup.py -q build_ext --inplace >/dev/null
[[ -f addon/locostyle/_native.abi3.so ]] || { echo "build_extension: the native module was not built" >&2; exit 1; }

stage=$(mktemp -d)
trap 'rm -rf "$stage"' EXIT
tar -C addon --exclude=__pycache__ --exclude='*.pyc' --exclude='*.tmp' -cf - locostyle | tar -xf - -C "$stage"

echo "-- validate (Blender $version)"
"$BLENDER" --command extension validate "$stage/locostyle"
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
echo "-- build"
"$BLENDER" --command extension build --source-dir "$stage/locostyle" --output-dir "$OUT"
zip=$(ls -t "$OUT"/locostyle-*.zip | head -n 1)
"$BLENDER" --command extension validate "$zip"
echo "built $zip"
