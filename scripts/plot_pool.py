#!/usr/bin/python3
"""A pool left alone, with and without a pre-roll: configs/still_pool.yaml
without its stream (12,500 particles, DFSPH, 2 cm spacing), 3 s, once from the
filled lattice and once after `solver.preroll: 3`. Plots the largest particle
speed and the roughness of the pool's top surface (RMS height of the mesh's
vertices on the top face, 0.1 m in from the walls) against the shot's time,
and writes the two previews of frame 37 (t = 1.5 s) beside the plot.

usage: plot_pool.py build/sphfx out.png
Takes about a minute on 2 cores (both runs side by side). Needs Debian's
python3-matplotlib (scripts/common.sh installs it).
"""
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sphfx, out = sys.argv[1], sys.argv[2]
shot = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "configs", "still_pool.yaml")
work = tempfile.mkdtemp(prefix="sphfx_pool_")
FRAMES, STILL = 73, 37


def run(preroll):
    d = os.path.join(work, f"preroll{preroll}")
    sets = ["--set", f"output={d}", "--set", f"solver.preroll={preroll}", "--set", f"frames=1-{FRAMES}",
            "--set", "fluids.water.emitters[0].rate=0"]
    subprocess.run([sphfx, "run", shot, "-q", *sets], check=True)
    subprocess.run([sphfx, "preview", shot, "-q", "--frames", str(STILL), *sets], check=True)
    frames = [json.loads(line) for line in open(os.path.join(d, "logs", "sim.jsonl"))]
    frames = [r for r in frames if r["type"] == "frame"]
    t = [r["time"] for r in frames]
    speed = [1000 * r["max_speed"] for r in frames]
    rough = []
    for r in frames:
        ys = []
        for line in open(os.path.join(d, "surface", f"surface.{r['frame']:04d}.obj")):
            if line.startswith("v "):
                x, y, z = map(float, line.split()[1:4])
                if y > 0.05 and 0.1 < x < 0.9 and 0.1 < z < 0.9:
                    ys.append(y)
        m = sum(ys) / len(ys)
        rough.append(1000 * math.sqrt(sum((y - m) ** 2 for y in ys) / len(ys)))
    return t, speed, rough, os.path.join(d, "preview", f"preview.{STILL:04d}.png")


with ThreadPoolExecutor(max_workers=2) as pool:
    (t0, v0, r0, img0), (t3, v3, r3, img3) = pool.map(run, (0, 3))

fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 6.5), dpi=120, sharex=True)
ax.semilogy(t0, [max(v, 0.5) for v in v0], color="#d62728", lw=1.4, label="from the filled lattice")
ax.semilogy(t3, [max(v, 0.5) for v in v3], color="#1f77b4", lw=1.4, label="after solver.preroll: 3")
ax.set_ylabel("largest particle speed [mm/s]")
ax.set_title("1 m pool, 10 cm deep, 2 cm spacing (12,500 particles), DFSPH, left alone")
ax.legend(loc="lower right")
ax.grid(alpha=0.3, which="both")
bx.plot(t0, r0, color="#d62728", lw=1.4)
bx.plot(t3, r3, color="#1f77b4", lw=1.4)
bx.axvline(t0[STILL - 1], color="grey", lw=0.8, ls=":")
bx.set_ylabel("top surface RMS height [mm]")
bx.set_xlabel("shot time t [s] (frame 1 = t 0)")
bx.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(out)
base = os.path.splitext(out)[0]
shutil.copy(img0, base + f"_lattice_{STILL:04d}.png")
shutil.copy(img3, base + f"_preroll_{STILL:04d}.png")
shutil.rmtree(work)
for name, t, v, r in (("lattice", t0, v0, r0), ("preroll 3", t3, v3, r3)):
    print(f"{name}: largest speed by second " +
          ", ".join(f"{min(v[i] for i in range(len(t)) if a <= t[i] < a + 1):.0f}-"
                    f"{max(v[i] for i in range(len(t)) if a <= t[i] < a + 1):.0f}" for a in (0, 1, 2)) +
          " mm/s; surface RMS " + ", ".join(f"{r[i]:.2f}" for i in range(0, len(t), 12)) + " mm every 0.5 s")
