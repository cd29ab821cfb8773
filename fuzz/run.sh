#!/usr/bin/env bash
# Builds the libFuzzer harnesses (clang, -fsanitize=fuzzer,address,undefined)
# and runs them one after the other (the machine is shared: one fuzzer at a time).
#
#   bash fuzz/run.sh                 build, then run bvh and store for RUNS executions each
#   bash fuzz/run.sh bvh             only the BVH reader/FK/writer harness
#   bash fuzz/run.sh store           only the store (model / library file) harness
#   RUNS=100000 bash fuzz/run.sh     a shorter run (default 10000000)
#   bash fuzz/run.sh build           build only
#
# New corpus entries go to $WORK/corpus-NAME (default /tmp/locostyle-fuzz), the
# committed seeds in fuzz/corpus/NAME are read only.  Crashes land in $WORK as
# crash-* files: copy them to tests/fuzz_regressions/ with a test.
set -euo pipefail
cd "$(dirname "$0")/.."
CC=${CC:-clang}
RUNS=${RUNS:-10000000}
MAX_LEN=${MAX_LEN:-4096}
WORK=${WORK:-/tmp/locostyle-fuzz}
BUILD=fuzz/build
mkdir -p "$BUILD" "$WORK"
FLAGS="-std=c11 -g -O1 -fno-omit-frame-pointer -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -D_POSIX_C_SOURCE=200809L -Inative/include -Inative/src"

build() {
    $CC $FLAGS -o "$BUILD/fuzz_bvh" fuzz/fuzz_bvh.c native/src/bvh_*.c native/src/file_temp.c native/src/error.c -lm
    $CC $FLAGS -o "$BUILD/fuzz_store" fuzz/fuzz_store.c native/src/store.c native/src/file_temp.c native/src/error.c
    # the store seeds are written by our own writer (plain build, no fuzzer)
    $CC -std=c11 -O1 -D_POSIX_C_SOURCE=200809L -Inative/include -o "$BUILD/make_store_seeds" \
        fuzz/make_store_seeds.c native/src/store.c native/src/file_temp.c native/src/error.c
    mkdir -p fuzz/corpus/store
    "$BUILD/make_store_seeds" fuzz/corpus/store
}

run() {
    local name=$1
    mkdir -p "$WORK/corpus-$name"
    echo "== fuzz_$name: $RUNS runs, max_len $MAX_LEN =="
    local t0=$SECONDS rc=0
    ( cd "$WORK" && ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1 \
        UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
        "$OLDPWD/$BUILD/fuzz_$name" -runs="$RUNS" -max_len="$MAX_LEN" -rss_limit_mb=2048 \
        -timeout=10 -print_final_stats=1 \
        "corpus-$name" "$OLDPWD/fuzz/corpus/$name" ) >"$WORK/fuzz_$name.log" 2>&1 || rc=$?
    grep -E '^(#[0-9]+ *(DONE|INITED)|==[0-9]+==|SUMMARY|stat::|Done|artifact_prefix|Test unit)' \
        "$WORK/fuzz_$name.log" || true
    echo "fuzz_$name: exit $rc after $((SECONDS - t0)) s (log $WORK/fuzz_$name.log)"
    return "$rc"
}

case "${1:-all}" in
build) build ;;
bvh | store) build; run "$1" ;;
all) build; run bvh; run store ;;
*) echo "usage: $0 [build|bvh|store|all]" >&2; exit 2 ;;
esac
