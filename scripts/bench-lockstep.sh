#!/usr/bin/env bash
# The lockstep campaign's speed against the model's (issue 22), measured in one sitting:
# `cargo bench --bench lockstep` (benches/lockstep.rs), then the ratios from criterion's
# estimates (the mean of each benchmark):
# - the shipped suite in lockstep on one core against `sim::simulate` over the same cases and
#   seconds: the lockstep's share of the simulator's speed (target: at least 0.5);
# - the sweep suite with --jobs 2 against --jobs 1 (target on 2 cores: at least 1.8x).
# Timings are the machine's: run it on a quiet one, and read the ratios, not the times.
#   scripts/bench-lockstep.sh [criterion options, e.g. --warm-up-time 1]
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
cargo bench --locked --bench lockstep -- "$@"
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$target/criterion" <<'PY'
import json, pathlib, sys
root = pathlib.Path(sys.argv[1])
def mean(group_prefix, name):
    [group] = [g for g in root.iterdir() if g.name.startswith(group_prefix)]
    est = json.loads((group / name / "new" / "estimates.json").read_text())
    return group.name, est["mean"]["point_estimate"] * 1e-9
g, lock = mean("shipped_suite_", "lockstep_jobs_1")
_, sim = mean("shipped_suite_", "simulate")
seconds = float(g.split("_")[2])
print(f"shipped suite ({seconds:.0f} s of model time): lockstep {lock * 1e3:.1f} ms "
      f"({seconds / lock:.0f}x real time), simulate {sim * 1e3:.1f} ms ({seconds / sim:.0f}x): "
      f"lockstep at {sim / lock:.2f} of the simulator's speed (target >= 0.5)")
g, one = mean("sweep_", "lockstep_jobs_1")
_, two = mean("sweep_", "lockstep_jobs_2")
print(f"{g.replace('_', ' ')}: --jobs 1 {one:.2f} s, --jobs 2 {two:.2f} s: {one / two:.2f}x "
      f"(target on 2 cores >= 1.8x)")
PY
