#!/usr/bin/env bash
# The main job on a fresh machine: install, build, and reproduce the paper.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cargo build --release --locked
./target/release/rollplant reproduce --out out/reproduce "$@"
