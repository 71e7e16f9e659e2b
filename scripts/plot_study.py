#!/usr/bin/python3
"""Plot a `sphfx study` CSV: error against wall time, Pareto front marked.

usage: plot_study.py study.csv study.png
Needs Debian's python3-matplotlib (scripts/common.sh installs it).
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

src, out = sys.argv[1], sys.argv[2]
with open(src, newline="") as f:
    rows = list(csv.DictReader(f))
if not rows:
    sys.exit("no rows")
fixed = {"study", "scene", "status", "particles", "substeps", "wall_seconds", "peak_rss_mib", "error", "pareto",
         "error_measure"}
header = list(rows[0].keys())
settings = header[2:header.index("status")]
ok = [r for r in rows if r["status"] == "ok"]
fig, ax = plt.subplots(figsize=(8, 5.5), dpi=120)
xs = [float(r["wall_seconds"]) for r in ok]
ys = [100 * float(r["error"]) for r in ok]
# one colour per solver method when the study compares them
methods = sorted({r.get("solver.method", "") for r in ok})
if methods != [""]:
    colours = ["#1f77b4", "#2ca02c", "#9467bd", "#8c564b"]
    for m, col in zip(methods, colours):
        pts = [(x, y) for r, x, y in zip(ok, xs, ys) if r.get("solver.method", "") == m]
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], c=col, s=28, label=f"{m or 'default'} run", zorder=2)
else:
    ax.scatter(xs, ys, c="#888888", s=28, label="run", zorder=2)
front = sorted((float(r["wall_seconds"]), 100 * float(r["error"]), r) for r in ok if r["pareto"] == "1")
ax.plot([p[0] for p in front], [p[1] for p in front], "-o", color="#d62728", ms=7, lw=1.5,
        label="Pareto front (no run is both faster and more accurate)", zorder=3)
SHORT = {"particle_spacing": "s", "kernel_ratio": "h/s", "stiffness": "k", "cfl": "cfl", "viscosity": "mu",
         "artificial_viscosity": "alpha", "method": "", "max_density_error": "eta"}
for r, x, y in zip(ok, xs, ys):
    label = ", ".join(f"{SHORT.get(k.split('.')[-1], k.split('.')[-1])}={r[k]}" if SHORT.get(k.split('.')[-1]) != ""
                      else r[k] for k in settings if r[k] != "")
    ax.annotate(label, (x, y), textcoords="offset points", xytext=(4, 3), fontsize=6.5, color="#333333")
ax.set_xscale("log")
if xs:
    ax.set_xlim(min(xs) / 1.5, max(xs) * 4)  # room for the labels
ax.set_xlabel("wall time of the run [s] (2 threads)")
ax.set_ylabel("error [%]")
ax.set_title(f"{rows[0]['study']}: {rows[0]['error_measure']}", fontsize=9)
ax.grid(True, which="both", alpha=0.3)
ax.legend(fontsize=8, loc="best")
names = ", ".join(f"{SHORT.get(k.split('.')[-1], k)} = {k}" for k in settings if SHORT.get(k.split('.')[-1]) != "")
fig.text(0.01, 0.005, f"{names}; s, h in m", fontsize=7, color="#555555")
failed = [r for r in rows if r["status"] != "ok"]
if failed:
    ax.text(0.01, 0.01, f"{len(failed)} run(s) failed (see CSV)", transform=ax.transAxes, fontsize=8, color="#d62728")
fig.tight_layout()
fig.savefig(out)
