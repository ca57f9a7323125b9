#!/usr/bin/env python3
"""Builds the kernel-CAN guest from an unpacked Debian kernel package.

Writes into --out:
- vmlinux: the ELF kernel taken out of the XZ payload of vmlinuz (QEMU boots it directly, which
  saves the in-guest decompression, a few seconds under TCG);
- initrd.gz: a busybox initramfs with the CAN and 9p modules (dependencies resolved from
  each module's modinfo, decompressed, in load order) and an /init that mounts the host's root read-only,
  the project folder read-write at its own path, creates vcan0 (CAN FD MTU, 72) and runs one command
  in a chroot.
"""

import argparse
import gzip
import io
import lzma
import os
import pathlib
import sys

# What the tests need: CAN, vcan, the SJA1000 driver of QEMU's emulated Kvaser PCI, sch_tbf (a
# slow "wire" on a vcan, to fill its TX queue for ENOBUFS) and 9p over virtio. Dependencies
# (can-dev for vcan in 6.x, 9pnet, netfs, virtio...) come from the modules' own modinfo, so a new
# kernel release that reshuffles them still works.
WANTED = [
    "can", "can_raw", "can_dev", "vcan",
    "sja1000", "kvaser_pci",
    "sch_tbf",
    "virtio_pci", "9pnet_virtio", "9p",
]

INIT = r"""#!/bin/busybox sh
/bin/busybox mkdir -p /proc /sys /dev /tmp /host
/bin/busybox --install -s /bin
export PATH=/bin:/sbin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
for m in $(cat /etc/modules.order); do
    insmod "/lib/modules/$m" || echo "rollplant-vm: insmod $m failed"
done
share=
cmd=
for w in $(cat /proc/cmdline); do
    case "$w" in
        rollplant.share=*) share="${w#*=}" ;;
        rollplant.cmd=*) cmd="${w#*=}" ;;
    esac
done
ip link set lo up
# MTU 72: vcan0 carries CAN FD frames as well as classic ones (tests/kernel_can.rs sends both).
ip link add dev vcan0 type vcan && ip link set vcan0 mtu 72 && ip link set vcan0 up
rc=0
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=512000 hostroot /host || rc=120
mount -t proc proc /host/proc
mount -t sysfs sysfs /host/sys
mount -t devtmpfs devtmpfs /host/dev
# The guest's /tmp goes in before the share: a repository under /tmp (a CI clone) must stay on
# top of it, with its mount point made in the fresh tmpfs.
mount -t tmpfs tmpfs /host/tmp
mkdir -p "/host$share" 2>/dev/null
mount -t 9p -o trans=virtio,version=9p2000.L,msize=512000,cache=none share "/host$share" || rc=121
if [ "$rc" = 0 ]; then
    chroot /host /bin/sh "$cmd"
    rc=$?
fi
sync
echo "ROLLPLANT_EXIT=$rc"
poweroff -f
"""


def extract_vmlinux(vmlinuz: pathlib.Path) -> bytes:
    blob = vmlinuz.read_bytes()
    start = blob.find(b"\xfd7zXZ\x00")
    while start >= 0:
        try:
            out = lzma.LZMADecompressor(format=lzma.FORMAT_XZ).decompress(blob[start:])
        except lzma.LZMAError:
            out = b""
        if out.startswith(b"\x7fELF"):
            return out
        start = blob.find(b"\xfd7zXZ\x00", start + 1)
    sys.exit(f"prepare_guest: no XZ-compressed ELF payload in {vmlinuz}")


def module_name(path: str) -> str:
    base = os.path.basename(path)
    for ext in (".ko.xz", ".ko.zst", ".ko.gz", ".ko"):
        if base.endswith(ext):
            base = base[: -len(ext)]
    return base.replace("-", "_")


def modinfo_depends(data: bytes) -> list:
    # The .modinfo section holds NUL-separated key=value strings; "depends=" names the modules
    # this one needs (what depmod would write into modules.dep, which the .deb does not ship).
    at = data.find(b"\0depends=")
    if at < 0:
        return []
    value = data[at + len(b"\0depends="): data.index(b"\0", at + 1)].decode()
    return [module_name(d) for d in value.split(",") if d]


def resolve_modules(moddir: pathlib.Path) -> list:
    paths = {module_name(str(p)): p for p in (moddir / "kernel").rglob("*.ko*")}
    builtin = set()
    if (moddir / "modules.builtin").exists():
        builtin = {module_name(l) for l in (moddir / "modules.builtin").read_text().split()}
    order = []
    blobs = {}

    def visit(name, stack=()):
        if name in blobs or name in builtin:
            return
        if name not in paths:
            sys.exit(f"prepare_guest: module {name} is neither in {moddir} nor built in")
        if name in stack:
            sys.exit(f"prepare_guest: module dependency cycle at {name}")
        data = read_module(paths[name])
        for d in modinfo_depends(data):
            visit(d, stack + (name,))
        blobs[name] = data
        order.append(name)

    for w in WANTED:
        visit(w)
    return [(n, blobs[n]) for n in order]


def read_module(path: pathlib.Path) -> bytes:
    data = path.read_bytes()
    if path.suffix == ".xz":
        return lzma.decompress(data)
    if path.suffix == ".gz":
        return gzip.decompress(data)
    if path.suffix == ".zst":
        sys.exit(f"prepare_guest: {path} is zstd-compressed; add a zstd step")
    return data


class Cpio:
    """Minimal newc writer: enough for an initramfs."""

    def __init__(self):
        self.buf = io.BytesIO()
        self.ino = 1

    def _entry(self, name: str, mode: int, data: bytes = b""):
        nameb = name.encode() + b"\0"
        hdr = "070701" + "".join(
            f"{v:08X}"
            for v in (self.ino, mode, 0, 0, 1, 0, len(data), 0, 0, 0, 0, len(nameb), 0)
        )
        self.ino += 1
        self.buf.write(hdr.encode() + nameb)
        self.buf.write(b"\0" * (-(110 + len(nameb)) % 4))
        self.buf.write(data)
        self.buf.write(b"\0" * (-len(data) % 4))

    def dir(self, name):
        self._entry(name, 0o040755)

    def file(self, name, data, mode=0o100644):
        self._entry(name, mode, data)

    def finish(self) -> bytes:
        self._entry("TRAILER!!!", 0)
        return self.buf.getvalue()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--root", required=True, type=pathlib.Path, help="dpkg-deb -x of the kernel")
    ap.add_argument("--out", required=True, type=pathlib.Path)
    ap.add_argument("--busybox", default="/bin/busybox", type=pathlib.Path)
    args = ap.parse_args()

    vmlinuz = sorted((args.root / "boot").glob("vmlinuz-*"))
    if not vmlinuz:
        sys.exit(f"prepare_guest: no vmlinuz in {args.root / 'boot'}")
    kver = vmlinuz[-1].name[len("vmlinuz-"):]
    (args.out / "vmlinux.tmp").write_bytes(extract_vmlinux(vmlinuz[-1]))
    os.replace(args.out / "vmlinux.tmp", args.out / "vmlinux")

    cpio = Cpio()
    for d in ("bin", "sbin", "etc", "lib", "lib/modules", "proc", "sys", "dev", "tmp", "host"):
        cpio.dir(d)
    cpio.file("bin/busybox", args.busybox.read_bytes(), 0o100755)
    cpio.file("init", INIT.encode(), 0o100755)
    order = []
    for name, data in resolve_modules(args.root / "lib/modules" / kver):
        cpio.file(f"lib/modules/{name}.ko", data)
        order.append(f"{name}.ko")
    cpio.file("etc/modules.order", ("\n".join(order) + "\n").encode())
    (args.out / "initrd.gz.tmp").write_bytes(gzip.compress(cpio.finish(), 6))
    os.replace(args.out / "initrd.gz.tmp", args.out / "initrd.gz")
    (args.out / "kernel-version").write_text(kver + "\n")
    print(f"prepare_guest: kernel {kver}, modules: {' '.join(order)}")


if __name__ == "__main__":
    main()
