#!/usr/bin/env bash
# Installs cyclictest (Debian's rt-tests) for `rollplant jitter --vs-cyclictest` and its test.
# Idempotent: does nothing when cyclictest is already on PATH.
set -euo pipefail
if command -v cyclictest >/dev/null 2>&1; then
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    SUDO="sudo"
fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq rt-tests
command -v cyclictest >/dev/null
