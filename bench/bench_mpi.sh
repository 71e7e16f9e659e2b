#!/usr/bin/env bash
# sphfx sim over MPI ranks against one process, on bench_solver's 3D dam
# break (column a x 2a x a, a = 0.2 m, in a tank 4a x 2.5a x a).
# Usage: bench/bench_mpi.sh [PARTICLES] [CONFIGS...]
#   PARTICLES  default 1000000
#   CONFIGS    RANKSxTHREADS, default: 1x2 2x1 2x2 1x2 2x1 (interleaved)
# Frames at FPS (default 600: ~23 substeps each) up to frame LAST (default
# 4); frame 1 is the initial state. Prints, per run, rank 0's phase times from the frame log
# (frames 3-4: frame 2 pays the first sort), M particle-steps/s, the share
# spent in the message layer, halo and migration bytes per rank per
# substep, and each rank's peak RSS.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SPHFX="${SPHFX:-$ROOT/build/sphfx}"
N="${1:-1000000}"
FPS="${FPS:-600}" LAST="${LAST:-4}"
shift || true
CONFIGS=("$@")
[ ${#CONFIGS[@]} -gt 0 ] || CONFIGS=(1x2 2x1 2x2 1x2 2x1)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
W="$(mktemp -d /tmp/sphfx_bench_mpi.XXXXXX)"
trap 'rm -rf "$W"' EXIT
read -r S W4 H25 D STIFF < <(python3 -c "
import math
a = 0.2; s = (a * 2 * a * a / $N) ** (1 / 3)
w = round(a / s) * s
print(s, 4 * w, 2.5 * w, w, (10 * math.sqrt(2 * 9.81 * 2 * a)) ** 2)")
cat > "$W/shot.yaml" <<YAML
frames: 1-$LAST
fps: $FPS
output: out
domain: {min: [0, 0, 0], max: [$W4, $H25, $D]}
gravity: [0, -9.81, 0]
particle_spacing: $S
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: $STIFF
    sources:
      - box: {min: [0, 0, 0], max: [$D, $(python3 -c "print(2 * $D)"), $D]}
solver: {cfl: 0.4}
YAML
echo "machine: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores; $(date -u +%F)"
printf '%-6s %9s %8s %10s %8s %12s %12s %s\n' run particles substeps "compute s" "M ps/s" "comm share" "halo B/rank/substep" "peak RSS MiB per rank"
for c in "${CONFIGS[@]}"; do
    ranks="${c%x*}" threads="${c#*x}"
    rm -rf "$W/out"
    if [ "$ranks" = 1 ]; then
        "$SPHFX" sim "$W/shot.yaml" -q --threads "$threads"
    else
        mpirun -n "$ranks" "$SPHFX" sim "$W/shot.yaml" -q --threads "$threads"
    fi
    python3 - "$W/out/logs/sim.jsonl" "$c" "$ranks" <<'PY'
import json, sys
recs = [json.loads(l) for l in open(sys.argv[1])]
fr = [r for r in recs if r.get("type") == "frame" and r["frame"] >= 3]
ranks = int(sys.argv[3])
sub = sum(r["substeps"] for r in fr)
ph = sum(sum(v for k, v in r["seconds_phases"].items() if k in ("sort", "density", "forces", "integrate")) for r in fr)
comm = sum(r["seconds_phases"].get("comm", 0) for r in fr)
halo = sum(r.get("halo_bytes", 0) for r in fr)
mig = sum(r.get("migration_bytes", 0) for r in fr)
n = fr[-1]["particles"]
rss = fr[-1].get("rank_peak_rss_mib", [fr[-1]["peak_rss_mib"]])
print(f"{sys.argv[2]:6} {n:9d} {sub:8d} {ph:10.2f} {n * sub / ph / 1e6:8.2f} {comm / ph:12.1%} "
      f"{halo / ranks / sub:12.0f} (+{mig / ranks / sub:.0f} migration) {' '.join(f'{x:.0f}' for x in rss)}")
PY
done
