#!/usr/bin/env bash
# Runs the kernel-CAN tests (tests/kernel_can.rs) against a real kernel's SocketCAN:
# - directly, where this machine has kernel CAN and a vcan0 that is up (a Linux bench);
# - otherwise inside a QEMU VM (scripts/vm/runner.sh as the cargo target runner), preparing it
#   first (packages, Debian kernel, initramfs; cached in .cache/vm/).
# Either way ROLLPLANT_REQUIRE_KERNEL_CAN=1, so a test that finds no kernel CAN fails instead of
# printing NOT RUN. The candump log the tests write goes to $ROLLPLANT_CANDUMP_DIR
# (default target/kernel-can/). Extra arguments go to `cargo test`.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$repo"
export ROLLPLANT_CANDUMP_DIR="${ROLLPLANT_CANDUMP_DIR:-$repo/target/kernel-can}"
export ROLLPLANT_REQUIRE_KERNEL_CAN=1

host_has_vcan0() {
    [ "$(cat /sys/class/net/vcan0/type 2>/dev/null)" = 280 ] || return 1
    # IFF_UP is bit 0 of the interface flags.
    [ $(( $(cat /sys/class/net/vcan0/flags) & 1 )) = 1 ] || return 1
    python3 -c 'import socket; socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)' 2>/dev/null
}

if host_has_vcan0; then
    echo "kernel-can: this host has kernel CAN and vcan0 is up: running tests/kernel_can.rs here" >&2
    exec cargo test --test kernel_can "$@"
fi

echo "kernel-can: no usable vcan0 on this host: running tests/kernel_can.rs in a QEMU VM" >&2
"$repo/scripts/vm/prepare.sh" >/dev/null
# Without --target the runner applies to the host triple, and the build reuses target/debug.
export CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER="$repo/scripts/vm/runner.sh"
exec cargo test --test kernel_can "$@"
