"""Sums up the lines of `rounds.sh`: per size, the median over the rounds of each program's
time and of the best peer's time over springbead's (each round's own ratio), their range,
and how many rounds fell under 3x; once with each round's median repeat, once with its
fastest.

    python3 benches/peers/ratios.py rounds.txt [more.txt ...]
"""

import statistics
import sys

times = {}
for path in sys.argv[1:]:
    for line in open(path):
        f = line.split()
        if len(f) == 6 and f[0] == "round":
            times.setdefault((path, f[1], int(f[3])), {})[f[2]] = (float(f[4]), float(f[5]))

for beads in sorted({k[2] for k in times}):
    rounds = [t for k, t in times.items() if k[2] == beads and len(t) == 3]
    for i, name in enumerate(["median repeat", "fastest repeat"]):
        ms = {p: [t[p][i] for t in rounds] for p in ("springbead", "taichi", "warp")}
        ratio = [min(t["taichi"][i], t["warp"][i]) / t["springbead"][i] for t in rounds]
        print(
            f"{beads} beads, {len(rounds)} rounds, {name}: springbead "
            f"{statistics.median(ms['springbead']):.3f} ms, taichi "
            f"{statistics.median(ms['taichi']):.2f}, warp {statistics.median(ms['warp']):.2f}; "
            f"best peer / springbead {statistics.median(ratio):.2f} "
            f"({min(ratio):.2f}-{max(ratio):.2f}), {sum(r < 3 for r in ratio)} under 3x"
        )
