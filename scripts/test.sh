#!/usr/bin/env bash
# The whole test suite on a fresh machine: installs what the tests need, runs them all, and says
# plainly what could not run here and why.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh --test

echo "== cargo test (release: the model tests simulate whole manoeuvres)"
cargo test --release --locked --all-targets
cargo test --release --locked --doc
