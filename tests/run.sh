#!/usr/bin/env bash
# The whole LocoStyle test suite: C unit tests, the Python module (pytest) and
# the tests that run inside a headless Blender (driven from pytest), on this machine's
# Blender (Debian 12: 3.4); then, when LOCOSTYLE_CHROOTS names them, the Blender tests on
# the Blenders of Debian 13 (trixie: 4.3) and Debian unstable (sid: 5.x), each in a cached
# chroot made by .ci/blender_chroot.sh (root and debootstrap needed).
#   bash tests/run.sh [PYTEST ARGS]                        this machine's Blender
#   LOCOSTYLE_CHROOTS=trixie,sid bash tests/run.sh         ... and 4.3 and 5.x (what .ci/run does)
# Uses /usr/bin/python3, the Python that Debian's Blender embeds.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${LOCOSTYLE_PYTHON:-/usr/bin/python3}
suites=${LOCOSTYLE_CHROOTS:-}
[[ $suites == all ]] && suites=trixie,sid
export LOCOSTYLE_CHROOTS=$suites
t_start=$SECONDS

echo "== native unit tests =="
make -s -C native test

echo "== build the Python module =="
"$PY" setup.py -q build_ext --inplace >/dev/null

if [[ -n $suites ]]; then
    # made (or found in the cache) first: the cross-version tests of pytest use them too
    for suite in ${suites//,/ }; do
        echo "== chroot $suite =="
        t0=$SECONDS
        rc=0; bash .ci/blender_chroot.sh "$suite" prepare || rc=$?
        if ((rc == 77)); then echo "   cannot make chroots here (reason above): the other Blenders are skipped"; suites=; export LOCOSTYLE_CHROOTS=; break
        elif ((rc)); then echo "FAILED: making the $suite chroot"; exit 1; fi
        echo "   ready in $((SECONDS - t0)) s"
    done
fi

echo "== pytest (Python core and Blender $(blender --version 2>/dev/null | awk '/^Blender/ {print $2; exit}')) =="
t0=$SECONDS
"$PY" -m pytest -q -rs -p no:cacheprovider tests "$@"
echo "   pytest took $((SECONDS - t0)) s"

if [[ -z $suites ]]; then
    echo "== Blender 4.3 and 5.x (Debian 13 and unstable chroots): skipped =="
    echo "   LOCOSTYLE_CHROOTS is not set; LOCOSTYLE_CHROOTS=trixie,sid bash tests/run.sh runs them"
    echo "   (as root with debootstrap; the chroots are cached in /var/cache/locostyle/chroots; .ci/run does this)"
else
    failed=()
    for suite in ${suites//,/ }; do
        echo "== Blender tests in the $suite chroot =="
        t0=$SECONDS
        rc=0; bash .ci/blender_chroot.sh "$suite" test || rc=$?
        if ((rc == 77)); then echo "   skipped (reason above)"
        elif ((rc)); then failed+=("$suite"); fi
        echo "   $suite took $((SECONDS - t0)) s"
    done
    if ((${#failed[@]})); then echo "FAILED: the Blender tests in ${failed[*]}"; exit 1; fi
fi
echo "== all tests passed in $((SECONDS - t_start)) s =="
