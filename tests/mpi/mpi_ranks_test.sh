#!/usr/bin/env bash
# sphfx sim over MPI ranks against one process: the caches must be the same
# bytes (sph_core.h, "Several processes"). Usage:
#   mpi_ranks_test.sh SPHFX MPIEXEC CONFIGS MODE
# MODE: dam_break | scene | preroll | torus | jet | fluids | resume | kill | sigterm | failure
set -euo pipefail
SPHFX="$1" MPIEXEC="$2" CONFIGS="$3" MODE="$4"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
WORK="$(mktemp -d /tmp/sphfx_mpi_${MODE}.XXXXXX)"
trap 'rm -rf "$WORK"' EXIT

fail() { echo "FAIL: $*" >&2; exit 1; }
# run OUT RANKS SHOT [args]: one process for RANKS = 0, else mpirun -n RANKS
# (one TBB thread per rank: the ranks share 2 cores).
run() {
    local out="$1" ranks="$2" shot="$3"
    shift 3
    if [ "$ranks" = 0 ]; then
        "$SPHFX" sim "$shot" --set output="$WORK/$out" -q "$@"
    else
        "$MPIEXEC" -n "$ranks" "$SPHFX" sim "$shot" --set output="$WORK/$out" -q --threads 1 "$@"
    fi
}
# same A B: every cache of A exists in B with the same bytes
same() {
    local a="$WORK/$1/cache" b="$WORK/$2/cache" n=0
    for f in "$a"/*.vdb; do
        cmp -s "$f" "$b/$(basename "$f")" || fail "$2: $(basename "$f") differs from $1's"
        n=$((n + 1))
    done
    [ "$n" -gt 0 ] || fail "$1 wrote no caches"
    echo "$2: $n caches equal to $1's"
}
# log_field OUT KEY: the KEY of every frame record of OUT's log, one per line
log_field() {
    python3 -c '
import json, sys
for line in open(sys.argv[1]):
    r = json.loads(line)
    if r.get("type") == "frame" and sys.argv[2] in r: print(json.dumps(r[sys.argv[2]]))
' "$WORK/$1/logs/sim.jsonl" "$2"
}

# The emitter scene (tests/data/scenes/emitter_paddle: open face, lifetimes,
# a moving collider, a vortex), copied to a fresh folder.
scene_shot() {
    mkdir -p "$WORK/scene"
    cp "$(dirname "$0")/../data/scenes/emitter_paddle/"{shot.yaml,paddle.obj} "$WORK/scene/"
    echo "$WORK/scene/shot.yaml"
}

# signal_run SIGNAL OUT: 2 ranks on the dam break, frames 1-8; after frame 3
# SIGNAL goes to one rank; returns the launcher's exit code (stderr in OUT.err)
signal_run() {
    local sig="$1" out="$2" launcher victim rc
    set +e
    "$MPIEXEC" -n 2 "$SPHFX" sim "$CONFIGS/dam_break.yaml" --set output="$WORK/$out" -q --threads 1 --frames 1-8 \
        2>"$WORK/$out.err" &
    launcher=$!
    for _ in $(seq 1200); do [ -f "$WORK/$out/cache/particles.0003.vdb" ] && break; sleep 0.1; done
    victim="$(pgrep -P "$launcher" | tail -1)"
    [ -n "$victim" ] || fail "no rank process under the launcher"
    kill "-$sig" "$victim"
    wait "$launcher"
    rc=$?
    set -e
    [ ! -f "$WORK/$out/cache/particles.0008.vdb" ] || fail "the run finished before the signal"
    return "$rc"
}
# ranks_gone PATTERN: true once no process's command line matches PATTERN,
# waiting up to 10 s (mpirun can return while the rank it kills is still
# exiting: a check right after the launcher's exit read one under load)
ranks_gone() {
    for _ in $(seq 100); do pgrep -f "$1" >/dev/null || return 0; sleep 0.1; done
    return 1
}
# resume_equal OUT: a 2-rank rerun of signal_run's shot resumes from a
# checkpoint and ends with one process's caches
resume_equal() {
    local o
    o="$("$MPIEXEC" -n 2 "$SPHFX" sim "$CONFIGS/dam_break.yaml" --set output="$WORK/$1" --threads 1 --frames 1-8 2>&1)"
    echo "$o" | grep -q "resumed from the checkpoint" || fail "$1: no resume: $o"
    same one "$1"
}

case "$MODE" in
dam_break)
    shot="$CONFIGS/dam_break.yaml"
    run one 0 "$shot" --frames 1-7
    for n in 2 3 4; do run r$n $n "$shot" --frames 1-7; same one r$n; done
    ;;
scene)
    # 5 ranks on 17 cell layers: the slabs beyond the fluid start empty
    shot="$(scene_shot)"
    run one 0 "$shot"
    for n in 2 3 5; do run r$n $n "$shot"; same one r$n; done
    first="$(log_field r5 rank_particles | sed -n 1p)"
    python3 -c "import sys; sys.exit(0 if 0 in $first else 1)" || fail "5 ranks: no slab started empty ($first)"
    echo "5 ranks, particles per rank in frame 2: $first"
    log_field r5 emitted | awk '{s += $1} END {if (s == 0) exit 1}' || fail "5 ranks: nothing emitted"
    ;;
dfsph)
    # the scene under DFSPH (collider samples, emitter, open face, vortex):
    # every cache array the same, pressure included (the frame-end sort left
    # DFSPH's pressure in the order before it: another particle's on 2 ranks)
    shot="$(scene_shot)"
    run one 0 "$shot" --frames 1-6 --set solver.method=dfsph
    for n in 2 3; do run r$n $n "$shot" --frames 1-6 --set solver.method=dfsph; same one r$n; done
    ;;
preroll)
    # solver.preroll: the ranks run the pre-roll's advances too (one gather
    # each); frame 1 is its end, the same bytes as one process's
    shot="$(scene_shot)"
    run one 0 "$shot" --frames 1-4 --set solver.preroll=0.2
    run r2 2 "$shot" --frames 1-4 --set solver.preroll=0.2
    same one r2
    [ "$(log_field r2 preroll_seconds)" = "0.2" ] || fail "2 ranks: frame 1's log has no preroll_seconds"
    run plain 0 "$shot" --frames 1-1
    ! cmp -s "$WORK/one/cache/particles.0001.vdb" "$WORK/plain/cache/particles.0001.vdb" ||
        fail "frame 1 of the pre-rolled run is the fill"
    ;;
torus)
    # the torus collider spans the slab bounds of 2 and 3 ranks
    shot="$CONFIGS/torus_box.yaml"
    args=(--frames 1-9 --set particle_spacing=0.02)
    run one 0 "$shot" "${args[@]}"
    for n in 2 3; do run r$n $n "$shot" "${args[@]}"; same one r$n; done
    log_field r3 collisions | awk '{s += $1} END {if (s == 0) exit 1}' || fail "no particle met the torus"
    ;;
jet)
    # a jet at 6 m/s along a 0.3 m open channel, 24 fps: 0.25 m per frame,
    # more than two slabs' width on 4 ranks; the emitter stops after frame 3
    # and the water falls out of the open end (gravity along +x): the slabs
    # empty
    mkdir -p "$WORK/jet"
    cat > "$WORK/jet/shot.yaml" <<'YAML'
frames: 1-10
fps: 24
domain: {min: [0, 0, 0], max: [0.3, 0.05, 0.05], open: [x+]}
gravity: [20, 0, 0]
output: out
particle_spacing: 0.004
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 2000
    emitters:
      - {shape: disc, center: [0.01, 0.025, 0.025], normal: [1, 0, 0], radius: 0.008, rate: 20000,
         velocity: [6, 0, 0], seed: 3, end_frame: 3}
YAML
    run one 0 "$WORK/jet/shot.yaml"
    run r4 4 "$WORK/jet/shot.yaml"
    same one r4
    widest=$(log_field r4 slab_bounds | python3 -c '
import json, sys
w = 0
for line in sys.stdin:
    b = json.loads(line)
    w = max(w, max(b[i + 1] - b[i] for i in range(1, len(b) - 2)))
print(w)')
    python3 -c "import sys; sys.exit(0 if 6.0 / 24 > 2 * $widest else 1)" ||
        fail "the jet moves 0.25 m per frame, not more than two inner slabs ($widest m widest)"
    echo "jet: 0.25 m per frame, inner slabs at most $widest m wide"
    log_field r4 rank_particles | python3 -c '
import json, sys
rows = [json.loads(l) for l in sys.stdin]
print("particles per rank, each frame:", rows)
emptied = [r for r in range(4) if any(a[r] > 0 and b[r] == 0 for a, b in zip(rows, rows[1:]))]
sys.exit(0 if emptied else 1)' || fail "no slab emptied"
    ;;
fluids)
    # two fluids of different density and viscosity, no-slip floor, wind
    mkdir -p "$WORK/fluids"
    cat > "$WORK/fluids/shot.yaml" <<'YAML'
frames: 1-8
fps: 60
domain: {min: [0, 0, 0], max: [0.12, 0.1, 0.03], no_slip: [y-]}
output: out
particle_spacing: 0.004
fluids:
  - name: oil
    rest_density: 800
    viscosity: 0.05
    stiffness: 300
    sources:
      - box: {min: [0, 0, 0], max: [0.04, 0.06, 0.03]}
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 300
    sources:
      - box: {min: [0.08, 0, 0], max: [0.12, 0.06, 0.03]}
forces:
  - {type: wind, velocity: [0, 0, 0.5], drag: 2}
YAML
    run one 0 "$WORK/fluids/shot.yaml"
    for n in 2 3; do run r$n $n "$WORK/fluids/shot.yaml"; same one r$n; done
    ;;
resume)
    # 2 ranks write frames 1-5 (checkpoints), 3 ranks resume and finish
    shot="$(scene_shot)"
    run one 0 "$shot"
    run mix 2 "$shot" --frames 1-5
    out="$("$MPIEXEC" -n 3 "$SPHFX" sim "$shot" --set output="$WORK/mix" --threads 1 2>&1)"
    echo "$out" | grep -q "resumed from the checkpoint of frame 5" || fail "3 ranks did not resume: $out"
    same one mix
    ;;
kill)
    # SIGKILL one of 2 ranks mid-run (after frame 3): mpirun stops the other
    # and fails; the next run resumes and the caches equal one process's
    shot="$CONFIGS/dam_break.yaml"
    run one 0 "$shot" --frames 1-8
    rc=0
    signal_run KILL k || rc=$?
    [ "$rc" -ne 0 ] || fail "the launcher succeeded although a rank was killed"
    echo "kill: the launcher exited $rc"
    ranks_gone "$WORK/k" || fail "a rank outlived the killed one by 10 s"
    resume_equal k
    ;;
sigterm)
    # SIGTERM to one of 2 ranks after frame 3 (as scancel signals a job's
    # tasks): the ranks agree on the stop at the next frame boundary, exit 4
    # with every written frame complete, and the next run resumes
    shot="$CONFIGS/dam_break.yaml"
    run one 0 "$shot" --frames 1-8
    rc=0
    signal_run TERM t || rc=$?
    [ "$rc" -eq 4 ] || fail "exit $rc after SIGTERM, expected 4: $(cat "$WORK/t.err")"
    grep -q "interrupted by signal 15 before frame" "$WORK/t.err" || fail "no interrupt message: $(cat "$WORK/t.err")"
    resume_equal t
    # SIGTERM to mpirun itself: OpenMPI kills its ranks (the frame in flight
    # is lost, every written one complete); the rerun resumes all the same
    set +e
    "$MPIEXEC" -n 2 "$SPHFX" sim "$CONFIGS/dam_break.yaml" --set output="$WORK/m" -q --threads 1 --frames 1-8 \
        2>"$WORK/m.err" &
    launcher=$!
    for _ in $(seq 1200); do [ -f "$WORK/m/cache/particles.0003.vdb" ] && break; sleep 0.1; done
    kill -TERM "$launcher"
    wait "$launcher"
    rc=$?
    set -e
    [ "$rc" -ne 0 ] || fail "mpirun exited 0 after its SIGTERM"
    ranks_gone "$WORK/m" || fail "a rank outlived mpirun's SIGTERM by 10 s"
    echo "SIGTERM to mpirun: exit $rc"
    resume_equal m
    ;;
failure)
    # a substep limit every rank reaches alike: exit 3 from all, one message
    # naming the frame; an I/O failure of rank 0 alone (its cache path is a
    # directory): MPI_Abort, exit 3, the path named; too many ranks
    shot="$CONFIGS/dam_break.yaml"
    set +e
    "$MPIEXEC" -n 2 "$SPHFX" sim "$shot" --set output="$WORK/f1" --set solver.max_substeps=5 -q --threads 1 \
        --frames 1-3 2>"$WORK/f1.err"
    rc=$?
    set -e
    [ "$rc" -eq 3 ] || fail "max_substeps: exit $rc, expected 3: $(cat "$WORK/f1.err")"
    [ "$(grep -c "frame 2: needed more than max_substeps = 5" "$WORK/f1.err")" -eq 1 ] ||
        fail "max_substeps: not one message naming frame 2: $(cat "$WORK/f1.err")"
    [ -f "$WORK/f1/.sphfx/sim/frame.0002.failed" ] || fail "max_substeps: no failure record for frame 2"
    mkdir -p "$WORK/f2/cache/particles.0002.vdb"
    set +e
    "$MPIEXEC" -n 2 "$SPHFX" sim "$shot" --set output="$WORK/f2" -q --threads 1 --frames 1-3 2>"$WORK/f2.err"
    rc=$?
    set -e
    [ "$rc" -eq 3 ] || fail "I/O: exit $rc, expected 3: $(cat "$WORK/f2.err")"
    grep -q "rank 0: error: .*particles.0002.vdb: write failed" "$WORK/f2.err" || fail "I/O: $(cat "$WORK/f2.err")"
    # more ranks than the domain has room for (17 layers, 3 each): bad input,
    # exit 2 from every rank, one message naming the shot file
    set +e
    "$MPIEXEC" -n 6 "$SPHFX" sim "$(scene_shot)" --set output="$WORK/f3" -q --threads 1 2>"$WORK/f3.err"
    rc=$?
    set -e
    [ "$rc" -eq 2 ] || fail "6 ranks: exit $rc, expected 2: $(cat "$WORK/f3.err")"
    [ "$(grep -c "shot.yaml: domain: the domain is 17 cells .* too few for 6 ranks" "$WORK/f3.err")" -eq 1 ] ||
        fail "6 ranks: not one message naming the shot: $(cat "$WORK/f3.err")"
    ;;
*) fail "unknown mode $MODE" ;;
esac
echo "PASS $MODE"
