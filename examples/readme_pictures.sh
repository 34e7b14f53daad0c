#!/usr/bin/env bash
# Regenerate the pictures in the README (docs/images/), from a checkout with rigctl installed.
set -euo pipefail
cd "$(dirname "$0")/.."
out=docs/images
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
rigctl demo --out "$tmp/demo" >/dev/null
cp "$tmp/demo/demo.png" "$out/demo.png"
rigctl plot examples/moves/zenith_orbit.toml -o "$out/zenith_orbit_plot.png" >/dev/null
rigctl render examples/moves/zenith_orbit.toml -o "$out/zenith_orbit.gif" --size 240x90 --fps 5 >/dev/null
rigctl gimbal-lock --out "$tmp/gl" >/dev/null
cp "$tmp/gl/gimbal_singular_values.png" "$tmp/gl/euler_vs_slerp.png" "$tmp/gl/keyhole_pan_rate.png" "$out/"
ls -l "$out"
