#!/usr/bin/env bash
# Runs every README command that can run without kernel CAN, as written (scripts/readme_check.py
# says how), against the release build; lists the ones it cannot run, with why.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked --quiet
python="$(scripts/python-env.sh 2>/dev/null | tail -1)"
exec "$python" scripts/readme_check.py README.md --rollplant target/release/rollplant
