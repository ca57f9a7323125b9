#!/usr/bin/env bash
# Builds rollplant's FMU (FMI 3.0 co-simulation) from crates/rollplant-fmu and packs it:
#   binaries/x86_64-linux/rollplant.so, modelDescription.xml (generated from the model crate's
#   parameter table and output catalogue), resources/vehicle.toml (the default vehicle file, whose
#   values are the parameters' start values).
# Usage: scripts/build-fmu.sh [OUT]      (default OUT: out/rollplant.fmu)
# Needs cargo and zip (scripts/install-deps.sh installs zip).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$repo/out/rollplant.fmu}"
case "$out" in /*) ;; *) out="$PWD/$out" ;; esac
target="${CARGO_TARGET_DIR:-$repo/target}"
command -v zip >/dev/null || { echo "build-fmu: zip not found (scripts/install-deps.sh installs it)" >&2; exit 1; }

cd "$repo"
cargo build --release --locked -p rollplant-fmu --lib --bin model-description >&2
stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
mkdir -p "$stage/binaries/x86_64-linux" "$stage/resources"
cp "$target/release/librollplant_fmu.so" "$stage/binaries/x86_64-linux/rollplant.so"
"$target/release/model-description" >"$stage/modelDescription.xml"
cp hil-config/vehicle.toml "$stage/resources/vehicle.toml"
mkdir -p "$(dirname "$out")"
rm -f "$out"
(cd "$stage" && zip -q -X -r "$out" modelDescription.xml binaries resources)
echo "build-fmu: wrote $out" >&2
echo "$out"
