#!/usr/bin/env bash
# The viewer's pace on a hardware GPU, in one run, for a machine lent with a GPU and no
# display (the `device` tool): `bench interactive --headless` (the same viewer, simulation
# thread, adaptive quality and frame code as the window, drawing offscreen at its pace) on
# the bunny as a newcomer gets it, quality adaptive and fixed, camera still and turning.
#
#   benches/gpu/viewer.sh [BINARY] [OUT]
#
# BINARY: a springbead built on a machine like this one (default target/release/springbead;
# `strip` it to carry it: the release build keeps debug info). OUT: where the CSVs and the
# log go (default $OUT, else /tmp/gpu-viewer). It prints the adapter, the CPU, and one line
# per phase (fps p50, real time); interactive.csv is the figure to quote, with the GPU named.
set -euo pipefail
bin=${1:-target/release/springbead}
out=${2:-${OUT:-/tmp/gpu-viewer}}
mkdir -p "$out"
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)}
{
  date -u
  nvidia-smi -L 2>/dev/null || echo "no nvidia-smi"
  lscpu | grep -E "Model name|^CPU\(s\)" || true
  grep -o -m1 'avx512f' /proc/cpuinfo || echo "no avx512f"
} | tee "$out/machine.txt"
# 300 frames per phase: adaptive on and off, the camera still, then turning 2 degrees a
# frame. The simulation backend is the viewer's default (auto: the GPU where it has what
# the solver needs).
"$bin" bench interactive --headless --frames 300 --orbit 2 --out "$out/interactive" \
  2>&1 | tee "$out/interactive.log"
cat "$out/interactive/interactive.csv"
