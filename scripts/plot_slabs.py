#!/usr/bin/python3
"""Plot how a run over MPI ranks split its domain, from its frame log:
the slab bounds along the split axis over time, and the particles per rank.

usage: plot_slabs.py logs/sim.jsonl slabs.png
Needs Debian's python3-matplotlib (scripts/common.sh installs it).
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

src, out = sys.argv[1], sys.argv[2]
recs = [json.loads(l) for l in open(src)]
frames = [r for r in recs if r.get("type") == "frame" and "slab_bounds" in r]
if not frames:
    sys.exit(f"{src}: no frame records of a run over several ranks")
t = [r["time"] for r in frames]
ranks = frames[-1]["ranks"]
axis = frames[-1]["slab_axis"]
fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6.5), dpi=120, sharex=True)
for k in range(1, ranks):
    a.step(t, [r["slab_bounds"][k] for r in frames], where="post", lw=1.6, label=f"bound {k - 1}|{k}")
reb = [r["time"] for r in frames if r.get("rebalanced")]
a.plot(reb, [a.get_ylim()[0]] * len(reb), "v", color="#555555", ms=5, label="rebalanced")
a.set_ylabel(f"slab bound along {axis} [m]")
a.set_title(f"{ranks} ranks: slab bounds (set at each frame's start) and particles per rank")
a.legend(fontsize=8, loc="best")
a.grid(alpha=0.3)
for k in range(ranks):
    b.step(t, [r["rank_particles"][k] for r in frames], where="post", lw=1.4, label=f"rank {k}")
b.set_xlabel("simulated time [s]")
b.set_ylabel("particles")
b.legend(fontsize=8, loc="best")
b.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(out)
print(f"wrote {out}")
