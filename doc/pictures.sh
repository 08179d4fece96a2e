#!/usr/bin/env bash
# Makes the README's picture strips from the shipped demos (assets/demos/*.toml): each demo
# replayed headless with `springbead replay`, in slices and offline (meshes), a few frames
# each, joined side by side into doc/pictures/DEMO_{slices,offline}.png.
#
# Usage: doc/pictures.sh [path/to/springbead]   (default: target/release/springbead)
# Needs python3 with no extra packages (the frames are joined by a small PNG writer below).
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-target/release/springbead}"
out=doc/pictures
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# Frames shown per demo (each demo's frame count, in four steps).
declare -A shown=(
  [bunny_poke]="0 25 50 74"
  [bunny_melt]="0 30 60 89"
  [egg_drop]="0 8 45 149"
)
width=240
height=180
for demo in bunny_poke bunny_melt egg_drop; do
  for kind in slices offline; do
    flag=()
    [ "$kind" = offline ] && flag=(--offline)
    "$bin" replay "assets/demos/$demo.toml" --out "$work/$demo-$kind" --force \
      --width "$width" --height "$height" "${flag[@]}" > /dev/null
    frames=()
    for f in ${shown[$demo]}; do
      frames+=("$work/$demo-$kind/$(printf 'frame_%05d.png' "$f")")
    done
    python3 doc/pictures_join.py "$out/${demo}_${kind}.png" "${frames[@]}"
  done
done
ls -l "$out"/*.png
