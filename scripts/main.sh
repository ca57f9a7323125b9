#!/usr/bin/env bash
# The main job on a fresh machine: install, build, then the bench: plant and ECU together replaying
# paper-fig5 at 75 km/h with the passive bar over vcan0 when it exists, else the in-process virtual
# bus (it says which). Options go to `rollplant bench` (e.g. --controller pid).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cargo build --release --locked
./target/release/rollplant bench "$@"
