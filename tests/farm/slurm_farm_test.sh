#!/usr/bin/env bash
# A real single-node Slurm on loopback (slurmctld + slurmd + munge from
# Debian), started here and stopped on exit, even on failure. Submits a shot
# with `sphfx farm submit`, checks every frame on disk (not job states),
# makes one surfacing task fail, resubmits and checks the gap is filled.
# Usage: slurm_farm_test.sh SPHFX_BINARY. Exit 77 = skipped (not root).
set -euo pipefail
BIN="$1"
if [ "$(id -u)" -ne 0 ]; then echo "SKIP: needs root to run slurmctld/slurmd"; exit 77; fi
pkgs=(slurmctld slurmd slurm-client munge)
missing=()
for p in "${pkgs[@]}"; do dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}" >/dev/null
fi

T="$(mktemp -d /tmp/sphfx-slurm.XXXXXX)"
chmod 755 "$T"
export SLURM_CONF="$T/slurm.conf"
MUNGE_PID="" CTLD_PID="" SLURMD_PID=""
cleanup() {
  set +e
  scontrol shutdown >/dev/null 2>&1
  for pid in $CTLD_PID $SLURMD_PID; do   # wait for the daemons, at most 20 s each
    for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
    kill -9 "$pid" 2>/dev/null
  done
  [ -n "$MUNGE_PID" ] && kill "$MUNGE_PID" 2>/dev/null && wait "$MUNGE_PID" 2>/dev/null
  rm -rf "$T"
}
trap cleanup EXIT

free_port() { /usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
CTLD_PORT=$(free_port); SLURMD_PORT=$(free_port)
mungekey --create --keyfile="$T/munge.key" >/dev/null 2>&1 || mungekey -c -k "$T/munge.key"
chmod 600 "$T/munge.key"
munged -F --key-file="$T/munge.key" --socket="$T/munge.socket.2" --pid-file="$T/munged.pid" \
  --log-file="$T/munged.log" --seed-file="$T/munge.seed" --force >"$T/munged.out" 2>&1 &
MUNGE_PID=$!
for _ in $(seq 50); do [ -S "$T/munge.socket.2" ] && break; sleep 0.1; done

CPUS=$(nproc)
MEM=$(( $(slurmd -C 2>/dev/null | sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p') * 9 / 10 ))
mkdir -p "$T/state" "$T/spool"
cat > "$SLURM_CONF" <<CONF
ClusterName=sphfx
SlurmctldHost=localhost
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$T/munge.socket.2,cred_expire=5
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$T/jobcomp.txt
MpiDefault=none
MailProg=/bin/true
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerParameters=batch_sched_delay=0,sched_interval=1,bf_interval=1
ReturnToService=2
MinJobAge=600
MaxArraySize=100001
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld -D -f "$SLURM_CONF" >/dev/null 2>&1 &
CTLD_PID=$!
slurmd -D -N localhost -f "$SLURM_CONF" >/dev/null 2>&1 &
SLURMD_PID=$!
for _ in $(seq 100); do [ "$(sinfo -h -N -o %T 2>/dev/null)" = "idle" ] && break; sleep 0.2; done
[ "$(sinfo -h -N -o %T)" = "idle" ] || { echo "FAIL: slurm node not idle"; cat "$T/slurmctld.log" | tail -20; exit 1; }

# The shot's folder has a space, an apostrophe and a percent sign: sbatch
# splits #SBATCH lines at spaces and expands % in file patterns (a shot in
# "my shot/" was refused: "Invalid directive found in batch script").
mkdir -p "$T/my shot's 100%"
cat > "$T/my shot's 100%/shot.yaml" <<'SHOT'
frames: 1-6
fps: 60
output: out
domain: {min: [0, 0, 0], max: [0.1, 0.1, 0.02]}
particle_spacing: 0.005
fluids:
  - name: water
    rest_density: 1000
    viscosity: 0.001
    stiffness: 200
    sources:
      - box: {min: [0, 0, 0], max: [0.04, 0.06, 0.02]}
surface: {voxel_size: 0.0025}
SHOT
SHOTF="$T/my shot's 100%/shot.yaml"
OUT="$T/my shot's 100%/out"

wait_idle() {  # until no job is pending or running
  for _ in $(seq 600); do [ -z "$(squeue -h -t PD,R,CG 2>/dev/null)" ] && return 0; sleep 0.2; done
  echo "FAIL: jobs did not finish"; squeue; exit 1
}
check_frames() {
  for f in 0001 0002 0003 0004 0005 0006; do
    for p in "cache/particles.$f.vdb" "surface/surface.$f.obj" "surface/surface.$f.vdb" "preview/preview.$f.png"; do
      [ -s "$OUT/$p" ] || { echo "FAIL: missing $p"; ls -R "$OUT"; exit 1; }
    done
  done
}

echo "== submit"
"$BIN" farm submit "$SHOTF" --engine slurm --chunk 2 | tee "$T/submit1.txt"
grep -q "submitted simulation job" "$T/submit1.txt"
grep -q "3 task(s)" "$T/submit1.txt"
wait_idle
check_frames
"$BIN" status "$SHOTF" | tee "$T/status1.txt"
grep -q "surface  done     6" "$T/status1.txt"
grep -q "preview  done     6" "$T/status1.txt"
[ -s "$OUT/preview/contact_sheet.png" ] || { echo "FAIL: no contact sheet"; exit 1; }

echo "== one task fails"
rm -f "$OUT/surface/surface.0003.obj" "$OUT/surface/surface.0004.obj"
mkdir "$OUT/surface/surface.0003.obj"            # cannot be written: the task for 3-4 fails
"$BIN" farm submit "$SHOTF" --engine slurm --chunk 2 | tee "$T/submit2.txt"
grep -q "1 task(s): 3-4" "$T/submit2.txt"
! grep -q "simulation job" "$T/submit2.txt"      # the caches are fine: no simulation
wait_idle
grep -q "JobState=FAILED" "$T/jobcomp.txt" || { echo "FAIL: no failed task recorded"; cat "$T/jobcomp.txt"; exit 1; }
[ ! -f "$OUT/surface/surface.0004.obj" ]          # frame 4 is after the failing frame 3 in the chunk

echo "== resubmit fills the gap"
rmdir "$OUT/surface/surface.0003.obj"
"$BIN" farm submit "$SHOTF" --engine slurm --chunk 2 | tee "$T/submit3.txt"
grep -q "1 task(s): 3-4" "$T/submit3.txt"
wait_idle
check_frames
"$BIN" farm submit "$SHOTF" --engine slurm | grep -q "nothing submitted"

echo "== the simulation over 2 MPI ranks (srun --mpi=pmix) writes one process's caches"
"$BIN" farm submit "$SHOTF" --engine slurm --ranks 2 --set output=out2 | tee "$T/submit4.txt"
grep -q "submitted simulation job" "$T/submit4.txt"
grep -q -- "--ntasks=2" "$OUT/../out2/.sphfx/farm/sim.sbatch"
wait_idle
for f in 0001 0002 0003 0004 0005 0006; do
  cmp "$OUT/cache/particles.$f.vdb" "$OUT/../out2/cache/particles.$f.vdb" ||
    { echo "FAIL: frame $f of the 2-rank job differs"; cat "$OUT/../out2/logs/"slurm-sim-*.out; exit 1; }
done
grep -q '"ranks":2' "$OUT/../out2/logs/sim.jsonl" || { echo "FAIL: the log does not say 2 ranks"; exit 1; }
echo "PASS"
