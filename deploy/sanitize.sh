#!/usr/bin/env bash
# The sanitizer builds (deploy/test.sh --sanitize runs this after the suite):
#   build-asan/  clang, ASan + UBSan, with the libFuzzer targets of fuzz/: every unit, CAN,
#                LiDAR, API and security test (not the closed-loop scenarios, which the
#                Release suite runs, nor the benchmarks), then each fuzz target's
#                regression inputs and FUZZ_SECONDS (60) of fuzzing from its seeds;
#   build-tsan/  g++, TSan: the threaded tests (service, control loop, CAN and LiDAR I/O,
#                the simulated machine, API and security).
# Any report fails the run: UBSan and TSan halt on their first, ASan always does, and
# LeakSanitizer reports at exit. Suppressions (deploy/sanitizers/) are only for
# third-party code, each with its reason.
#
#   deploy/sanitize.sh [address|thread|fuzz]...   (default: all three, in that order)
set -euo pipefail
cd "$(dirname "$0")/.."

JOBS=${JOBS:-$(nproc)}
FUZZ_SECONDS=${FUZZ_SECONDS:-60}
supp=$PWD/deploy/sanitizers
# alloc_dealloc_mismatch=0: clang 14 at -O3 with libstdc++ 12's headers reports the temporary
# buffer of std::stable_sort (operator new(nothrow) in get_temporary_buffer, released by the
# header's own delete) as "operator new vs free", inside the standard library's code; the
# check is off for that reason only (every other ASan check stays on).
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=1:alloc_dealloc_mismatch=0"
export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$supp/ubsan.supp"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$supp/tsan.supp"

start=$(date +%s)
stage() { echo "deploy/sanitize.sh: $1 ($(( $(date +%s) - start )) s in)"; }

# Both builds: -O1 (the sanitizers' own cost dominates at run time; -O3 only lengthens the
# compile) and the libraries as unity builds (CMakeLists.txt), for CI's time.
fast_build=(-DCMAKE_UNITY_BUILD=ON -DCMAKE_UNITY_BUILD_BATCH_SIZE=16 "-DCMAKE_CXX_FLAGS_RELEASE=-O1 -DNDEBUG")

# The targets the threaded tests need (api_process_test runs the binary).
tsan_targets=(server_test can_test lidar_test machine_test api_test security_test fleet_test craneassist)

configure_asan() {
  if ! command -v clang++ >/dev/null 2>&1; then
    echo "deploy/sanitize.sh: clang++ is missing (deploy/install-deps.sh installs clang)" >&2
    exit 1
  fi
  CXX=clang++ cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=Release -DCRANEASSIST_SANITIZE=address \
    -DCRANEASSIST_FUZZ=ON -DCRANEASSIST_FUZZ_SECONDS="$FUZZ_SECONDS" "${fast_build[@]}" >/dev/null
  cmake --build build-asan -j "$JOBS"
  stage "ASan + UBSan build done"
}

run_address() {
  configure_asan
  # The threaded tests one at a time: they run real-time loops and wait on the wall clock,
  # and the instrumented code is several times slower; beside each other they would
  # measure the load, not the code.
  (cd build-asan && ctest --output-on-failure -j "$JOBS" --timeout 900 -LE 'scenario|bench|fuzz|threaded' \
    -E '^fuzz\.')
  (cd build-asan && ctest --output-on-failure -j 1 --timeout 900 -L threaded)
  (cd build-asan && ctest --output-on-failure -R '^fuzz\..*\.regressions$')
  stage "ASan + UBSan tests passed"
}

run_fuzz() {
  [ -d build-asan/fuzz ] || configure_asan
  # Two targets at a time (each is one process on one core).
  (cd build-asan && ctest --output-on-failure -j "$JOBS" -L fuzz --timeout $((FUZZ_SECONDS * 3 + 120)))
  # Executions per target, as libFuzzer's final statistics give them.
  for log in build-asan/Testing/Temporary/LastTest.log; do
    awk '/^[0-9]+\/[0-9]+ Test: fuzz\./ { name = $3 } /stat::number_of_executed_units/ { print "deploy/sanitize.sh: " name ": " $2 " executions" }' "$log"
  done
  stage "fuzzing passed"
}

run_thread() {
  cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=Release -DCRANEASSIST_SANITIZE=thread "${fast_build[@]}" >/dev/null
  cmake --build build-tsan -j "$JOBS" --target "${tsan_targets[@]}"
  stage "TSan build done"
  (cd build-tsan && ctest --output-on-failure -j 1 --timeout 900 -L threaded)
  stage "TSan tests passed"
}

what=("$@")
[ ${#what[@]} -gt 0 ] || what=(address fuzz thread)
for w in "${what[@]}"; do
  case "$w" in
    address) run_address ;;
    fuzz) run_fuzz ;;
    thread) run_thread ;;
    *) echo "deploy/sanitize.sh: unknown part '$w' (address, fuzz or thread)" >&2; exit 2 ;;
  esac
done
