#!/usr/bin/env bash
# Clean-clone CI runs on a loaded machine: clones this repository at one commit N times (default
# 3) into fresh folders and runs `CI=true bash .ci/run` in each, one after another, with one core
# kept busy by `stress-ng --cpu 1` beside them, and prints each run's exit status and time.
#   scripts/loaded-ci.sh [N [COMMIT]]      (COMMIT: default HEAD)
# Logs: target/loaded-ci/run-K.log. Exit status 1 if any run failed.
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-3}"
[[ "$runs" =~ ^[1-9][0-9]*$ ]] || { echo "usage: $0 [RUNS [COMMIT]]" >&2; exit 2; }
rev=$(git rev-parse --verify "${2:-HEAD}^{commit}")
repo=$(pwd)
command -v stress-ng >/dev/null || scripts/install-deps.sh --test
out="$repo/target/loaded-ci"
mkdir -p "$out"
stress-ng --cpu 1 --timeout 0 --quiet &
load=$!
trap 'kill "$load" 2>/dev/null || true' EXIT
echo "loaded-ci: $runs clean-clone CI runs of $rev, stress-ng --cpu 1 (pid $load) beside them"
bad=0
for k in $(seq "$runs"); do
    clone=$(mktemp -d /tmp/rollplant-ci.XXXXXX)
    git clone -q "$repo" "$clone"
    git -C "$clone" checkout -q "$rev"
    t0=$(date +%s)
    set +e
    (cd "$clone" && CI=true bash .ci/run) >"$out/run-$k.log" 2>&1
    rc=$?
    set -e
    echo "run $k of $runs: exit $rc in $(( $(date +%s) - t0 )) s"
    grep -E '^ +Summary |kernel-CAN|^FAILED|failed:' "$out/run-$k.log" | tail -6 | sed 's/^/    /' || true
    ((rc == 0)) || bad=$((bad + 1))
    rm -rf "$clone"
done
echo "loaded-ci: $((runs - bad)) of $runs green"
((bad == 0))
