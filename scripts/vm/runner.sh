#!/usr/bin/env bash
# Runs one command (a test binary and its arguments) inside a QEMU VM with a real Linux kernel
# that has SocketCAN, vcan0, and two emulated Kvaser PCI (SJA1000) controllers, can0 and can1,
# on one emulated CAN bus.
# Usable as a cargo target runner:
#   CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER=scripts/vm/runner.sh cargo test --test kernel_can
# The guest sees the host's root read-only and the repository read-write at the same path, runs
# the command in a chroot with the same working directory, and reports its exit code on the
# serial console (QEMU itself exits 0 either way); this script exits with that code.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
[ "$#" -ge 1 ] || { echo "usage: $0 PROGRAM [ARGS...]" >&2; exit 2; }
kdir="$("$repo/scripts/vm/prepare.sh" | tail -1)"

run="$(mktemp -d "$repo/.cache/vm/run.XXXXXX")"
trap 'rm -rf "$run"' EXIT
{
    echo "cd $(printf %q "$PWD") || exit 126"
    echo "export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
    echo "export HOME=/tmp ROLLPLANT_IN_VM=1 ROLLPLANT_REQUIRE_KERNEL_CAN=1"
    for v in RUST_BACKTRACE RUST_LOG ROLLPLANT_CANDUMP_DIR; do
        [ -n "${!v:-}" ] && echo "export $v=$(printf %q "${!v}")"
    done
    # Through a pipe, so the program does not take the serial console for a terminal (colour
    # codes); the exit code goes around the pipe (dash has no pipefail).
    printf '{'; printf ' %q' "$@"; echo '; echo $? > /tmp/rollplant-rc; } 2>&1 | cat'
    echo 'exit "$(cat /tmp/rollplant-rc)"'
} > "$run/cmd.sh"

start=$(date +%s%N)
# TCG only: KVM exists on these machines but a guest hardly boots with it (see can.md).
timeout "${ROLLPLANT_VM_TIMEOUT:-900}" qemu-system-x86_64 \
    -accel tcg -cpu max -m 1024 -smp 2 \
    -display none -vga none -serial stdio -monitor none -no-reboot -nic none \
    -kernel "$kdir/vmlinux" -initrd "$kdir/initrd.gz" \
    -append "console=ttyS0 quiet loglevel=1 panic=-1 rollplant.share=$repo rollplant.cmd=$run/cmd.sh" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap,id=hostroot \
    -virtfs "local,path=$repo,mount_tag=share,security_model=none,id=share" \
    -object can-bus,id=canbus0 -device kvaser_pci,canbus=canbus0 -device kvaser_pci,canbus=canbus0 \
    </dev/null 2>&1 | tr -d '\r' | tee "$run/console.log" | grep -avE '^ROLLPLANT_EXIT=|^\[ *[0-9.]+\] reboot: Power down$' || true
end=$(date +%s%N)

rc="$(grep -a '^ROLLPLANT_EXIT=' "$run/console.log" | tail -1 | cut -d= -f2 || true)"
ms=$(( (end - start) / 1000000 ))
echo "vm-runner: QEMU start to power-off $((ms / 1000)).$(printf %03d $((ms % 1000))) s, guest exit code ${rc:-none}" >&2
if [ -z "$rc" ]; then
    echo "vm-runner: the guest did not report an exit code (boot failure or timeout); console above" >&2
    exit 125
fi
exit "$rc"
