#!/usr/bin/env bash
# Prepares what the kernel-CAN VM needs, idempotently, into .cache/vm/ of the repository:
# host packages (QEMU, busybox-static, can-utils), Debian's standard kernel unpacked
# (never installed into the host's /boot), an uncompressed vmlinux and a busybox initramfs
# holding the CAN, vcan, SJA1000/Kvaser and 9p modules.
# Prints the directory holding vmlinux and initrd.gz on its last line.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cache="${ROLLPLANT_VM_CACHE:-$repo/.cache/vm}"
mkdir -p "$cache"

need_pkgs=()
command -v qemu-system-x86_64 >/dev/null || need_pkgs+=(qemu-system-x86)
[ -x /bin/busybox ] && /bin/busybox --list 2>/dev/null | grep -qx insmod || need_pkgs+=(busybox-static)
command -v candump >/dev/null || need_pkgs+=(can-utils)
if [ "${#need_pkgs[@]}" -gt 0 ]; then
    echo "prepare: installing ${need_pkgs[*]}" >&2
    apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need_pkgs[@]}" >&2
fi

# The metapackage points at the current kernel of this Debian release; resolving it each time
# follows point releases instead of pinning a version that disappears from the archive.
kpkg="$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')"
if [ -z "$kpkg" ]; then
    apt-get update -qq >&2
    kpkg="$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')"
fi
[ -n "$kpkg" ] || { echo "prepare: cannot resolve linux-image-amd64 with apt-cache depends" >&2; exit 1; }

kdir="$cache/$kpkg"
if [ ! -f "$kdir/initrd.gz" ] || [ ! -f "$kdir/vmlinux" ] || [ "$repo/scripts/vm/prepare_guest.py" -nt "$kdir/initrd.gz" ]; then
    mkdir -p "$kdir"
    # Keep the .deb (about 70 MB) so a rebuild needs no download; the unpacked tree (about
    # 400 MB) is only needed while building.
    if ! ls "$kdir"/*.deb >/dev/null 2>&1; then
        echo "prepare: downloading $kpkg" >&2
        ( cd "$kdir" && apt-get download "$kpkg" >&2 )
    fi
    rm -rf "$kdir/root"
    dpkg-deb -x "$kdir"/*.deb "$kdir/root"
    python3 "$repo/scripts/vm/prepare_guest.py" --root "$kdir/root" --out "$kdir" >&2
    rm -rf "$kdir/root"
fi
echo "$kdir"
