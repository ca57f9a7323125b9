#!/usr/bin/env bash
# The real-time tests on a loaded machine: runs nextest's `realtime` group (.config/nextest.toml)
# N times (default 10) with one core kept busy by `stress-ng --cpu 1`, and prints each test's
# failures with their reason and how long it all took. What the real-time tests assert must hold
# here: every rejection, timeout or late frame explained by a stall the test measured.
#   scripts/stress-tests.sh [N]
# JUnit files: target/stress/run-K.xml. Exit status 1 if any run had a failure.
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-10}"
[[ "$runs" =~ ^[1-9][0-9]*$ ]] || { echo "usage: $0 [RUNS]  (RUNS a positive integer)" >&2; exit 2; }

scripts/install-deps.sh --test
python="$(scripts/python-env.sh | tail -1)"
bash scripts/rt-tests.sh
cargo nextest run --profile ci --release --locked --all-targets --no-run

out=target/stress
rm -rf "$out"
mkdir -p "$out"
stress-ng --cpu 1 --timeout 0 --quiet &
load=$!
trap 'kill "$load" 2>/dev/null || true' EXIT
echo "stress-tests: stress-ng --cpu 1 (pid $load) keeps one of $(nproc) cores busy"

start=$(date +%s)
bad=0
for k in $(seq "$runs"); do
    t0=$(date +%s)
    set +e
    cargo nextest run --profile ci --release --locked --all-targets --no-fail-fast \
        -E 'group(realtime)' >"$out/run-$k.log" 2>&1
    rc=$?
    set -e
    cp target/nextest/ci/junit.xml "$out/run-$k.xml"
    summary=$(grep -E '^ +Summary ' "$out/run-$k.log" | tail -1 | sed 's/^ *//')
    echo "run $k of $runs: exit $rc in $(( $(date +%s) - t0 )) s: ${summary:-no summary (see $out/run-$k.log)}"
    if ((rc != 0)); then
        bad=$((bad + 1))
        "$python" scripts/junit_failures.py "$out/run-$k.xml" | sed 's/^/    /'
    fi
done
echo "== stress-tests: $runs runs of the realtime group beside stress-ng --cpu 1 in $(( $(date +%s) - start )) s"
"$python" scripts/junit_failures.py "$out"/run-*.xml
echo "$bad of $runs runs had a failure"
((bad == 0))
