#!/usr/bin/env bash
# Installs what rollplant needs on a fresh Debian machine, idempotently (zip: scripts/build-fmu.sh
# packs the FMU with it). Usage:
#   scripts/install-deps.sh            # build + plots (the main job)
#   scripts/install-deps.sh --test     # also the test suite's tools
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(pkg-config libfontconfig1-dev libfreetype-dev fonts-dejavu-core zip)
if [[ "${1:-}" == "--test" ]]; then
  # can-utils: log2asc in tests/candump_tools.rs; chromium: the screenshot of `rollplant test`'s
  # HTML report in tests/campaign.rs; stress-ng: the load of scripts/stress-tests.sh
  packages+=(python3-venv can-utils chromium stress-ng)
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

if [[ "${1:-}" == "--test" ]]; then
  # The test runner, pinned: .config/nextest.toml uses group(), which needs 0.9.133 or later.
  nextest=0.9.143
  if ! cargo nextest --version 2>/dev/null | grep -q "^cargo-nextest $nextest "; then
    echo "install-deps: cargo install cargo-nextest $nextest (found: $(cargo nextest --version 2>/dev/null | head -1 || echo none))"
    cargo install --locked cargo-nextest --version "$nextest"
  fi
fi
