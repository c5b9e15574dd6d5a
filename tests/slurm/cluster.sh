#!/usr/bin/env bash
# A single-node Slurm cluster for the sweep tests (Debian's slurm-wlm and munge), everything in
# one folder: `cluster.sh start DIR` starts munged, slurmctld and slurmd and waits for the node
# to be idle; `cluster.sh stop DIR` stops them by their pid files. Clients find the cluster with
# SLURM_CONF=DIR/slurm.conf. Run as root (the daemons run as root here).
set -euo pipefail
cmd=$1
dir=$(cd "$2" && pwd)

stop() {
  for f in slurmd.pid slurmctld.pid munged.pid; do
    if [ -s "$dir/$f" ]; then
      pid=$(cat "$dir/$f")
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -9 "$pid" 2>/dev/null || true
      rm -f "$dir/$f"
    fi
  done
}

case "$cmd" in
  start)
    host=$(hostname -s)
    cpus=$(nproc)
    mkdir -p "$dir/spool/ctld" "$dir/spool/d" "$dir/munge"
    chmod 700 "$dir/munge"
    dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
    chmod 400 "$dir/munge/munge.key"
    munged --force --socket="$dir/munge/munge.socket" --key-file="$dir/munge/munge.key" \
      --pid-file="$dir/munged.pid" --log-file="$dir/munge/munged.log" --seed-file="$dir/munge/munged.seed"
    cat > "$dir/slurm.conf" <<CONF
ClusterName=behave-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/spool/ctld
SlurmdSpoolDir=$dir/spool/d
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
SlurmctldPort=$((20000 + RANDOM % 20000))
SlurmdPort=$((40000 + RANDOM % 20000))
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SchedulerType=sched/backfill
MpiDefault=none
KillWait=5
InactiveLimit=0
MinJobAge=600
NodeName=$host CPUs=$cpus RealMemory=20000 State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
    export SLURM_CONF="$dir/slurm.conf"
    slurmctld -f "$dir/slurm.conf"
    slurmd -f "$dir/slurm.conf"
    for _ in $(seq 100); do
      if sinfo -h -o '%t' 2>/dev/null | grep -qx 'idle'; then exit 0; fi
      sleep 0.2
    done
    echo "cluster.sh: the node did not come up idle within 20 s:" >&2
    sinfo >&2 || true
    tail -n 5 "$dir/slurmctld.log" "$dir/slurmd.log" >&2 || true
    stop
    exit 1
    ;;
  stop) stop ;;
  *) echo "usage: cluster.sh start|stop DIR" >&2; exit 2 ;;
esac
