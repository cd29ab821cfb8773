#!/usr/bin/env bash
# Newer Blenders from Debian's own packages, in cached chroots (needs root and debootstrap).
#
#   .ci/blender_chroot.sh SUITE prepare          build the chroot, or reuse the cached one
#   .ci/blender_chroot.sh SUITE run CMD [ARG...]  run CMD inside it (mounts set up, then removed)
#   .ci/blender_chroot.sh SUITE test [PYTEST...]  copy this checkout in, build the native module
#                                                 there, run pytest on tests/ (or PYTEST args)
#   .ci/blender_chroot.sh SUITE shell             an interactive shell inside
#   .ci/blender_chroot.sh SUITE remove            delete the cached chroot
#
# SUITE: trixie (Debian 13: Blender 4.3, Python 3.13) or sid (Debian unstable: Blender 5.x,
# Python 3.14).  Chroots live in $LOCOSTYLE_CHROOT_CACHE (default /var/cache/locostyle/chroots)
# and are reused while their package list is unchanged.  The mirror is the machine's own
# (the first URIs: of /etc/apt/sources.list.d/debian.sources; $LOCOSTYLE_MIRROR overrides).
# /proc, /sys, /dev, /dev/pts (and /dev/shm) are bind-mounted while a command runs and
# unmounted by a trap whatever happens; /work/shared (the real capture), when present, is
# mounted read-only at the same place so tests that need it run; $LOCOSTYLE_CHROOT_OUT (a
# host folder), when set, is mounted at /work/out for results to keep.
#
# Exit status: the command's; 77 when the chroot cannot be made here (not root, no
# debootstrap, unknown suite), with the reason on stderr.
set -euo pipefail

HERE=$(cd "$(dirname "$0")/.." && pwd)
SUITE=${1:-}
ACTION=${2:-}
shift 2 2>/dev/null || true
CACHE=${LOCOSTYLE_CHROOT_CACHE:-/var/cache/locostyle/chroots}
SHARED=${LOCOSTYLE_SHARED:-$(dirname "$HERE")/shared}
# inside the chroot the checkout is copied to /work/ci-locostyle, so ../shared is /work/shared
INNER=/work/ci-locostyle

# Everything the test suite needs inside (the packages demo.sh checks for, too).  Debian's
# blender package does not pull in EGL, which rendering needs, nor (5.x) python3-cattr and
# python3-requests, without which Blender's own extension add-on (bl_pkg: `blender --command
# extension ...`) fails to register.  The build tools make the native module there.
PACKAGES=(blender python3-numpy python3-pytest python3-dev python3-setuptools build-essential
          pkg-config libopenblas-dev libegl1 libegl-mesa0 libgl1-mesa-dri xvfb xauth
          python3-cattr python3-requests python3-matplotlib clang ca-certificates)

die() { echo "blender_chroot: $*" >&2; exit 1; }
cannot() { echo "blender_chroot: cannot run here: $*" >&2; exit 77; }

case $SUITE in
    trixie|sid) ;;
    ""|-h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) cannot "unknown suite '$SUITE' (expected trixie or sid)" ;;
esac
case $ACTION in
    prepare|run|test|shell|remove) ;;
    *) die "unknown action '$ACTION' (expected prepare, run, test, shell or remove)" ;;
esac
[[ $(id -u) -eq 0 ]] || cannot "chroots need root (this is uid $(id -u))"
command -v debootstrap >/dev/null || cannot "debootstrap is not installed (apt-get install debootstrap)"

ROOT=$CACHE/$SUITE
mkdir -p "$CACHE"
# one user of a chroot at a time
exec 9>"$CACHE/.$SUITE.lock"
flock 9

mirror() {
    if [[ -n ${LOCOSTYLE_MIRROR:-} ]]; then echo "$LOCOSTYLE_MIRROR"; return; fi
    local m
    m=$(awk '/^URIs:/ {print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)
    echo "${m:-http://deb.debian.org/debian}"
}

MOUNTS=()
unmount_all() {
    local i
    for ((i = ${#MOUNTS[@]} - 1; i >= 0; i--)); do
        umount "${MOUNTS[i]}" 2>/dev/null || umount -l "${MOUNTS[i]}" 2>/dev/null || \
            echo "blender_chroot: could not unmount ${MOUNTS[i]}" >&2
    done
    MOUNTS=()
}
# A command inside runs in its own process group so a signal to this script
# reaches all of it: Ctrl-C or a kill stops the whole tree, then the mounts go.
CHILD=
stop_child() {  # stop_child SIGNAL: forward, give it 10 s, then kill what is left
    [[ -n $CHILD ]] || return 0
    kill -"$1" -- -"$CHILD" 2>/dev/null || true
    local i
    for ((i = 0; i < 100; i++)); do
        kill -0 -- -"$CHILD" 2>/dev/null || break
        sleep 0.1
    done
    kill -KILL -- -"$CHILD" 2>/dev/null || true
    wait "$CHILD" 2>/dev/null || true
    CHILD=
}
trap unmount_all EXIT
trap 'stop_child INT; exit 130' INT
trap 'stop_child TERM; exit 143' TERM

bind() {  # bind SRC DST [ro]
    mkdir -p "$2"
    mount --bind "$1" "$2"
    MOUNTS+=("$2")
    if [[ ${3:-} == ro ]]; then mount -o remount,bind,ro "$2"; fi
}

mount_all() {
    local dir=$1
    bind /proc "$dir/proc"
    bind /sys "$dir/sys"
    bind /dev "$dir/dev"
    bind /dev/pts "$dir/dev/pts"
    if mountpoint -q /dev/shm; then bind /dev/shm "$dir/dev/shm"; fi
    ln -sfn ../proc/self/mounts "$dir/etc/mtab"
    cp -L /etc/resolv.conf "$dir/etc/resolv.conf" 2>/dev/null || true
}

in_root() {  # in_root DIR CMD...: a clean environment, keeping the OpenBLAS pins
    local dir=$1; shift
    local envs=(HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
                LANG=C.UTF-8 DEBIAN_FRONTEND=noninteractive TERM="${TERM:-dumb}")
    local v
    for v in $(compgen -e); do
        case $v in
            LOCOSTYLE_CHROOTS|LOCOSTYLE_CHROOT_OUT|LOCOSTYLE_CHROOT_CACHE) ;;
            OPENBLAS_*|LOCOSTYLE_*|OMP_NUM_THREADS) envs+=("$v=${!v}") ;;
        esac
    done
    envs+=(LOCOSTYLE_IN_CHROOT="$SUITE")
    chroot "$dir" /usr/bin/env -i "${envs[@]}" "$@"
}

in_root_session() {  # in_root_session DIR CMD...: in_root in a process group of its own; its status
    # (started with job control on: without it a background command would ignore SIGINT,
    # and so would everything it runs, Ctrl-C tests included)
    set -m
    in_root "$@" &
    CHILD=$!
    set +m
    local rc=0
    wait "$CHILD" || rc=$?
    CHILD=
    return "$rc"
}

stamp() { printf '%s\n' "$SUITE" "${PACKAGES[@]}"; }

prepare() {
    if [[ -f $ROOT/.locostyle-ready ]] && [[ $(cat "$ROOT/.locostyle-ready") == "$(stamp)" ]]; then
        echo "blender_chroot: reusing $ROOT ($(in_root "$ROOT" dpkg-query -W -f='${Version}' blender 2>/dev/null))"
        return
    fi
    local t0=$SECONDS work=$ROOT
    if [[ ! -f $ROOT/.locostyle-bootstrapped ]]; then
        work=$ROOT.partial
        rm -rf "$work"
        echo "blender_chroot: debootstrap --variant=minbase $SUITE $work $(mirror)"
        debootstrap --variant=minbase "$SUITE" "$work" "$(mirror)" > "$CACHE/$SUITE.debootstrap.log" 2>&1 || {
            tail -n 20 "$CACHE/$SUITE.debootstrap.log" >&2; die "debootstrap failed (log: $CACHE/$SUITE.debootstrap.log)"; }
        touch "$work/.locostyle-bootstrapped"
        echo "blender_chroot: debootstrap took $((SECONDS - t0)) s"
    fi
    # no services start inside; sid's Release file is past its Valid-Until date on this mirror
    printf '#!/bin/sh\nexit 101\n' > "$work/usr/sbin/policy-rc.d"
    chmod +x "$work/usr/sbin/policy-rc.d"
    echo 'Acquire::Check-Valid-Until "false";' > "$work/etc/apt/apt.conf.d/99locostyle"
    mount_all "$work"
    local t1=$SECONDS
    in_root "$work" apt-get -q update > "$CACHE/$SUITE.apt.log" 2>&1 || {
        tail -n 20 "$CACHE/$SUITE.apt.log" >&2; die "apt-get update failed (log: $CACHE/$SUITE.apt.log)"; }
    in_root "$work" apt-get install -y -q --no-install-recommends "${PACKAGES[@]}" >> "$CACHE/$SUITE.apt.log" 2>&1 || {
        tail -n 20 "$CACHE/$SUITE.apt.log" >&2; die "apt-get install failed (log: $CACHE/$SUITE.apt.log)"; }
    in_root "$work" apt-get clean
    unmount_all
    stamp > "$work/.locostyle-ready"
    [[ $work == "$ROOT" ]] || { rm -rf "$ROOT"; mv "$work" "$ROOT"; }
    echo "blender_chroot: packages took $((SECONDS - t1)) s; $SUITE ready in $((SECONDS - t0)) s" \
         "($(in_root "$ROOT" dpkg-query -W -f='blender ${Version}' blender), $(du -sh "$ROOT" | cut -f1))"
}

copy_checkout() {
    # the tracked and untracked (not ignored) files, fresh; the native module built here
    # before (and its objects) are kept, so an unchanged source is not compiled again
    local dst=$ROOT$INNER keep=$ROOT/work/.ci-keep
    rm -rf "$keep"
    mkdir -p "$keep"
    if [[ -d $dst ]]; then
        [[ -d $dst/build ]] && mv "$dst/build" "$keep/build"
        [[ -f $dst/addon/locostyle/_native.abi3.so ]] && mv "$dst/addon/locostyle/_native.abi3.so" "$keep/"
    fi
    rm -rf "$dst"
    mkdir -p "$dst"
    if git -C "$HERE" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
        (cd "$HERE" && git ls-files -z --cached --others --exclude-standard | \
            tar --null -T - --ignore-failed-read -cf - 2>/dev/null) | tar -xf - -C "$dst"
    else
        tar -C "$HERE" --exclude=.git --exclude=build --exclude='*.so' --exclude=__pycache__ -cf - . | \
            tar -xf - -C "$dst"
    fi
    [[ -d $keep/build ]] && mv "$keep/build" "$dst/build"
    [[ -f $keep/_native.abi3.so ]] && mv "$keep/_native.abi3.so" "$dst/addon/locostyle/"
    rm -rf "$keep"
}

# the native module, built inside (reused while no source changed); its log on failure
BUILD_MODULE='build_module() { python3 setup.py -q build_ext --inplace > /tmp/locostyle-build.log 2>&1 || {
    tail -n 30 /tmp/locostyle-build.log >&2; echo "blender_chroot: building the native module failed" >&2; return 1; }; }'

enter() {  # enter CMD...: mounts, the shared capture read-only, the command
    mount_all "$ROOT"
    if [[ -d $SHARED ]]; then bind "$SHARED" "$ROOT/work/shared" ro; fi
    if [[ -n ${LOCOSTYLE_CHROOT_OUT:-} ]]; then mkdir -p "$LOCOSTYLE_CHROOT_OUT"; bind "$LOCOSTYLE_CHROOT_OUT" "$ROOT/work/out"; fi
    printf '%s\n' "$BUILD_MODULE" > "$ROOT/etc/locostyle-build.sh"
    if [[ ${INTERACTIVE:-} ]]; then
        in_root "$ROOT" "$@"
    else
        in_root_session "$ROOT" /usr/bin/env BASH_ENV=/etc/locostyle-build.sh "$@"
    fi
}

main() {
    case $ACTION in
        remove)
            rm -rf "$ROOT" "$ROOT.partial"; echo "blender_chroot: removed $ROOT" ;;
        prepare)
            prepare ;;
        run)
            prepare >&2
            (($#)) || die "run needs a command"
            copy_checkout
            enter /bin/bash -c 'cd "$0" && build_module && exec "$@"' "$INNER" "$@" ;;
        shell)
            prepare
            INTERACTIVE=1 enter /bin/bash ;;
        test)
            prepare
            copy_checkout
            t0=$SECONDS
            if (($#)); then args=("$@"); else
                args=(tests)
            fi
            enter /bin/bash -c 'cd "$0" && set -e
                echo "== $(blender --version 2>/dev/null | head -n 1), $(python3 --version), numpy $(python3 -c "import numpy; print(numpy.__version__)") =="
                build_module
                exec python3 -m pytest -q -rs -p no:cacheprovider "$@"' "$INNER" "${args[@]}"
            ;;
    esac
}

# (the whole file is read before anything runs: editing it during a run is harmless)
main "$@"
