#!/usr/bin/env bash
# The whole test suite on a fresh machine: installs what the tests need (apt packages, the pinned
# cargo-nextest, the Python checkers in .venv, cyclictest, the QEMU VM for kernel CAN) and runs
# every test, one red test never hiding the rest:
# 1. cargo-nextest, profile `ci` of .config/nextest.toml: every test in its own process, the
#    `realtime` group one at a time with the machine to itself, the rest in parallel, a timeout
#    per test, no retries, --no-fail-fast; JUnit at target/nextest/ci/junit.xml;
# 2. the doc tests (nextest does not run them), then every README command that runs without
#    kernel CAN, as written (scripts/readme-check.sh);
# 3. the kernel-CAN tests (tests/kernel_can.rs) on a real kernel: this host's vcan0, else a QEMU
#    VM; JUnit at target/kernel-can/junit.xml. They run whatever 1 and 2 gave.
# Each failed test is named at the end with its reason; a part that could not run (the VM could
# not be prepared) is a failure too. Exit status 1 if anything failed or did not run.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/install-deps.sh --test
python="$(scripts/python-env.sh | tail -1)"
bash scripts/rt-tests.sh            # cyclictest, for the jitter comparison tests

failed=()
junit=()
start=$(date +%s)

echo "== cargo nextest (profile ci: release build, the realtime group alone and one at a time)"
if ! cargo nextest run --profile ci --release --locked --workspace --all-targets --no-fail-fast; then
    failed+=("cargo nextest (the tests are named below)")
fi
[ -f target/nextest/ci/junit.xml ] && junit+=(target/nextest/ci/junit.xml)

echo "== doc tests"
cargo test --release --locked --workspace --doc || failed+=("doc tests")

echo "== the README's commands, as written (scripts/readme-check.sh)"
scripts/readme-check.sh || failed+=("README commands (scripts/readme-check.sh, above)")

echo "== kernel CAN: tests/kernel_can.rs on a real kernel (this host's vcan0, else a QEMU VM)"
mkdir -p target/kernel-can
vm_log=target/kernel-can/cargo-test.log
if [ -e /sys/class/net/vcan0 ] || prepare_log=$(scripts/vm/prepare.sh 2>&1 >/dev/null); then
    set +e
    scripts/vm/kernel-can-tests.sh --release --locked 2>&1 | tee "$vm_log"
    rc=${PIPESTATUS[0]}
    set -e
    "$python" scripts/libtest_junit.py kernel_can "$vm_log" target/kernel-can/junit.xml
    junit+=(target/kernel-can/junit.xml)
    ((rc == 0)) || failed+=("kernel CAN tests (exit status $rc)")
    "$python" tests/python/check_vm_candump.py dbc/rollplant.dbc target/kernel-can/candump-vcan0.log \
        || failed+=("the VM's candump log read by python-can and cantools")
    "$python" tests/python/check_vm_bench.py dbc/rollplant.dbc target/kernel-can \
        || failed+=("the VM bench's frames read by cantools")
else
    echo "$prepare_log" >&2
    failed+=("kernel CAN tests NOT RUN: the VM could not be prepared (scripts/vm/prepare.sh output above)")
fi

echo "== summary ($(( $(date +%s) - start )) s)"
((${#junit[@]})) && { "$python" scripts/junit_failures.py "${junit[@]}" || true; }
echo "kernel CAN tests ran in $([ -e /sys/class/net/vcan0 ] && echo "this host's vcan0" || echo "the QEMU VM")"
if ((${#failed[@]})); then
    printf 'FAILED: %s\n' "${failed[@]}" >&2
    exit 1
fi
echo "every test ran and passed"
