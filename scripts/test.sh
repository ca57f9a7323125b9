#!/usr/bin/env bash
# The whole test suite on a fresh machine: installs what the tests need (apt packages, the Python
# checkers in .venv, the QEMU VM for kernel CAN) and runs every test. A part that cannot run here
# (the VM cannot be prepared) fails the suite: it is named at the end and the exit status is 1.
# A developer without a VM runs the rest with `cargo test --release --all-targets` after
# `scripts/install-deps.sh --test && scripts/python-env.sh`.
set -euo pipefail
cd "$(dirname "$0")/.."
not_run=()

scripts/install-deps.sh --test
scripts/python-env.sh >/dev/null
bash scripts/rt-tests.sh            # cyclictest, for the jitter comparison tests

echo "== cargo test (release: the model tests simulate whole manoeuvres)"
cargo test --release --locked --all-targets
cargo test --release --locked --doc

echo "== kernel CAN: tests/kernel_can.rs on a real kernel (this host's vcan0, else a QEMU VM)"
if [ -e /sys/class/net/vcan0 ] || prepare_log=$(scripts/vm/prepare.sh 2>&1 >/dev/null); then
  scripts/vm/kernel-can-tests.sh --release --locked
  .venv/bin/python tests/python/check_vm_candump.py dbc/rollplant.dbc target/kernel-can/candump-vcan0.log
  .venv/bin/python tests/python/check_vm_bench.py dbc/rollplant.dbc target/kernel-can
else
  echo "$prepare_log" >&2
  not_run+=("kernel CAN tests: the VM could not be prepared (see scripts/vm/prepare.sh output above)")
fi

echo "== summary"
if ((${#not_run[@]})); then
  printf 'NOT RUN (a failure): %s\n' "${not_run[@]}" >&2
  exit 1
else
  echo "every test ran (kernel CAN ones in $( [ -e /sys/class/net/vcan0 ] && echo "this host's vcan0" || echo "the QEMU VM"))"
fi
