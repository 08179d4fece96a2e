#!/usr/bin/env bash
# Makes the README's picture strips from the shipped demos (assets/demos/*.toml): each demo
# replayed headless with `springbead replay`, in slices and offline (meshes), three frames
# each, joined side by side into doc/pictures/DEMO_{slices,offline}.png.
#
# Usage: doc/pictures.sh [path/to/springbead]   (default: target/release/springbead)
# Needs python3 with no extra packages (doc/pictures_join.py joins the frames).
set -euo pipefail
cd "$(dirname "$0")/.."
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/xdg-$(id -u)-$$}"
mkdir -p -m700 "$XDG_RUNTIME_DIR"
bin="${1:-target/release/springbead}"
out=doc/pictures
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# Frames shown per demo: three, spread over its frames (every EVERY-th frame is drawn).
declare -A every=([bunny_poke]=37 [bunny_melt]=44 [egg_drop]=74)
# Three frames and two 4-px gaps: a 476-px strip.
width=156
height=120
for demo in bunny_poke bunny_melt egg_drop; do
  for kind in slices offline; do
    flag=()
    [ "$kind" = offline ] && flag=(--offline)
    "$bin" replay "assets/demos/$demo.toml" --out "$work/$demo-$kind" --force \
      --width "$width" --height "$height" --every "${every[$demo]}" "${flag[@]}" > /dev/null
    frames=()
    for k in 0 1 2; do
      frames+=("$work/$demo-$kind/$(printf 'frame_%05d.png' $((k * every[$demo])))")
    done
    python3 doc/pictures_join.py "$out/${demo}_${kind}.png" "${frames[@]}"
  done
done
ls -l "$out"/*.png
