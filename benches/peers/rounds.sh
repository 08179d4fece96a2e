#!/usr/bin/env bash
# Interleaved rounds of springbead's CPU step against the same step in Taichi and in Warp
# (doc/benchmarks.md): each round runs springbead's `bench speed` (fused explicit Euler,
# CPU only), then each peer at each size, so slow spells of the machine fall on all three.
#
#   benches/peers/rounds.sh ROUNDS SIZES STEPS REPEATS OUT
#
# SIZES is a comma-separated list of bead counts (the bunny's). The bodies are written to
# OUT/body<N> once (`springbead build --raw-out`). SPRINGBEAD names the binary (default
# target/release/springbead), PYTHON a Python with taichi, warp-lang and numpy (default
# python3). Prints one line a program, size and round:
#   round R PROGRAM BEADS MEDIAN_MS MIN_MS
# and `benches/peers/ratios.py` sums the lines up.
set -euo pipefail
if [ $# -ne 5 ]; then
  echo "usage: $0 ROUNDS SIZES STEPS REPEATS OUT" >&2
  exit 2
fi
rounds=$1 sizes=$2 steps=$3 repeats=$4 out=$5
here=$(cd "$(dirname "$0")" && pwd)
sb=${SPRINGBEAD:-$here/../../target/release/springbead}
py=${PYTHON:-python3}
mkdir -p "$out"
for n in ${sizes//,/ }; do
  [ -f "$out/body$n/body.json" ] || "$sb" build --scene bunny --beads "$n" --raw-out "$out/body$n" >/dev/null
done
for r in $(seq "$rounds"); do
  "$sb" bench speed --sizes "$sizes" --integrator explicit-euler --no-gpu --steps "$steps" \
    --repeats "$repeats" --out "$out/springbead_$r" >/dev/null 2>&1
  # speed.csv: backend,path,integrator,beads,connections,stage,ms_median,ms_min,...
  awk -F, -v r="$r" '$1 == "cpu" && $2 == "fused" && $6 == "step" {
    print "round", r, "springbead", $4, $7, $8 }' "$out/springbead_$r/speed.csv"
  for n in ${sizes//,/ }; do
    for fw in taichi warp; do
      "$py" "$here/peer_step.py" --framework "$fw" --body "$out/body$n" --threads 2 \
        --steps "$steps" --repeats "$repeats" 2>/dev/null | tail -1 |
        "$py" -c "import json, sys; j = json.load(sys.stdin); print('round $r $fw $n', j['ms_median'], j['ms_min'])"
    done
  done
done
