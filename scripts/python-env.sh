#!/usr/bin/env bash
# Creates the project's Python environment (.venv at the repo root) with the checkers the test
# suite uses: cantools (DBC parse/encode/decode), python-can (candump log reader, buses),
# msgpack (python-can's udp_multicast needs it but does not declare it), autosar-e2e (AUTOSAR E2E
# profiles 1 and 2, the independent check of the plant's E2E checksums) and websockets (the
# Foxglove WebSocket viewer of tests/live_foxglove.rs) and fmpy (loads, validates and simulates the
# FMU of crates/rollplant-fmu: tests/fmu.rs, examples/fmu/close_loop.py).
# Idempotent: a .venv that already has exactly these pins is left alone.
# Usage: scripts/python-env.sh            (prints the venv's python path on its last line)
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
pins=(cantools==45.1.0 python-can==4.6.1 msgpack==1.2.4 autosar-e2e==1.0.0 junitparser==3.2.0 websockets==17.4 fmpy==0.3.32)
stamp="$venv/.rollplant-pins"
want="${pins[*]}"

if [[ -x "$venv/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$want" ]] \
    && "$venv/bin/python" -c 'import cantools, can, msgpack, e2e, websockets, fmpy' 2>/dev/null; then
    echo "python-env: $venv is up to date ($want)" >&2
    echo "$venv/bin/python"
    exit 0
fi

py="${PYTHON:-python3}"
if ! command -v "$py" >/dev/null; then
    echo "python-env: no $py on PATH; install Python 3 (Debian: apt-get install python3 python3-venv)" >&2
    exit 1
fi
if ! "$py" -c 'import venv, ensurepip' 2>/dev/null; then
    echo "python-env: $py lacks venv/ensurepip; install it (Debian: apt-get install python3-venv)" >&2
    exit 1
fi

echo "python-env: creating $venv with $want" >&2
"$py" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "${pins[@]}"
"$venv/bin/python" -c 'import cantools, can; print("python-env: cantools", cantools.__version__, "python-can", can.__version__)' >&2
echo "$want" >"$stamp"
echo "$venv/bin/python"
