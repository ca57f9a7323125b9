#!/usr/bin/env bash
# Installs what rollplant needs on a fresh Debian machine, idempotently. Usage:
#   scripts/install-deps.sh            # build + plots (the main job)
#   scripts/install-deps.sh --test     # also the test suite's tools
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(pkg-config libfontconfig1-dev libfreetype-dev fonts-dejavu-core)
if [[ "${1:-}" == "--test" ]]; then
  # can-utils: log2asc in tests/candump_tools.rs; chromium: the screenshot of `rollplant test`'s
  # HTML report in tests/campaign.rs
  packages+=(python3-venv can-utils chromium)
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "install-deps: apt-get install ${missing[*]}"
  SUDO=""; [[ $(id -u) -eq 0 ]] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
command -v cargo >/dev/null || { echo "install-deps: cargo not found; install Rust (https://rustup.rs)" >&2; exit 1; }
