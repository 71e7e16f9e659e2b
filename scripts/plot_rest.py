#!/usr/bin/python3
"""Plot how still a resting water column gets: the largest particle speed
at each frame's end over 4 s, for DFSPH in the domain box and in a
collider tank and for WCSPH, from bench/dfsph_column's output.

usage: plot_rest.py build/bench/dfsph_column rest.png
Runs the bench five times (about 5 minutes on 2 cores). Needs Debian's
python3-matplotlib (scripts/common.sh installs it).
"""
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

bench, out = sys.argv[1], sys.argv[2]
# label, arguments after "0.1 40" (frames of 0.1 s, 4 s)
runs = [
    ("DFSPH, domain box, cfl 0.2", ["box", "dfsph", "0.0005", "0.2"]),
    ("DFSPH, domain box, cfl 0.1 (shot default)", ["box", "dfsph", "0.0005", "0.1"]),
    ("DFSPH, collider tank, cfl 0.2", ["tank", "dfsph", "0.0005", "0.2"]),
    ("DFSPH, collider tank, cfl 0.1", ["tank", "dfsph", "0.0005", "0.1"]),
    ("WCSPH k = 1000, domain box, cfl 0.4", ["box", "wcsph"]),
]
fig, ax = plt.subplots(figsize=(8, 4.5), dpi=120)
for label, args in runs:
    text = subprocess.run([bench, "0.1", "40", *args], check=True, capture_output=True, text=True).stdout
    t, v = [], []
    for line in text.splitlines()[1:]:
        cols = line.split()
        t.append(float(cols[1]))
        v.append(1000 * float(cols[7]))
    ax.semilogy(t, v, lw=1.6, label=label)
    print(f"{label}: largest speed from 3 s on {min(v[29:]):.2f}-{max(v[29:]):.2f} mm/s")
ax.axhline(1.0, color="#555555", ls="--", lw=1, label="issue 11: 1 mm/s")
ax.set_xlabel("t [s]")
ax.set_ylabel("largest particle speed [mm/s]")
ax.set_title("12 cm water column at 4 mm (2,700 particles, mu = 0.01 Pa s) from the rest lattice")
ax.legend(fontsize=8)
ax.grid(True, which="both", alpha=0.3)
fig.tight_layout()
fig.savefig(out)
