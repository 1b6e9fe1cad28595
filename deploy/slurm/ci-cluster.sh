#!/usr/bin/env bash
# A one-node Slurm cluster for CI, as root: munged, slurmctld and slurmd
# with a private config, key, spool and sockets under STATE (nothing in
# /etc is touched).
#
#   deploy/slurm/ci-cluster.sh start STATE   # prints `export SLURM_CONF=…`
#   deploy/slurm/ci-cluster.sh stop STATE    # stops the daemons it started, by PID
#
# Needs Debian's slurmctld, slurmd and munge packages.
set -euo pipefail
cmd=${1:?usage: ci-cluster.sh start|stop STATE}
state=${2:?usage: ci-cluster.sh start|stop STATE}

stop() {
    for d in slurmd slurmctld munged; do
        f="$state/$d.pid"
        [[ -f $f ]] || continue
        pid=$(cat "$f")
        kill "$pid" 2>/dev/null || true
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$pid" 2>/dev/null || true
        rm -f "$f"
    done
}

case $cmd in
start)
    for b in munged slurmctld slurmd sbatch; do
        command -v "$b" >/dev/null || { echo "ci-cluster: $b not installed (apt-get install -y slurmctld slurmd munge)" >&2; exit 2; }
    done
    mkdir -p "$state"
    chmod 700 "$state"
    mkdir -p "$state/ctld" "$state/spool" "$state/munge"
    chmod 700 "$state/munge"
    host=$(hostname -s)
    cpus=$(nproc)
    [[ -f $state/munge/munge.key ]] || { dd if=/dev/urandom bs=1 count=1024 of="$state/munge/munge.key" status=none; chmod 400 "$state/munge/munge.key"; }
    cat > "$state/slurm.conf" <<CONF
ClusterName=kneerigci
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$state/munge/munge.socket
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
StateSaveLocation=$state/ctld
SlurmdSpoolDir=$state/spool
SlurmctldPidFile=$state/slurmctld.daemon.pid
SlurmdPidFile=$state/slurmd.daemon.pid
SlurmctldLogFile=$state/slurmctld.log
SlurmdLogFile=$state/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
    munged --force --key-file="$state/munge/munge.key" --socket="$state/munge/munge.socket" \
        --pid-file="$state/munge/munged.pid" --log-file="$state/munge/munged.log" \
        --seed-file="$state/munge/munge.seed" --foreground </dev/null >>"$state/munged.out" 2>&1 &
    echo $! > "$state/munged.pid"
    for _ in $(seq 50); do [[ -S $state/munge/munge.socket ]] && break; sleep 0.1; done
    export SLURM_CONF="$state/slurm.conf"
    # The daemons' stdio go to files: a caller capturing this script's
    # output must see it end.
    slurmctld -D -f "$SLURM_CONF" </dev/null >>"$state/slurmctld.out" 2>&1 &
    echo $! > "$state/slurmctld.pid"
    slurmd -D -f "$SLURM_CONF" </dev/null >>"$state/slurmd.out" 2>&1 &
    echo $! > "$state/slurmd.pid"
    for _ in $(seq 150); do
        if sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
            echo "export SLURM_CONF=$SLURM_CONF"
            exit 0
        fi
        sleep 0.2
    done
    echo "ci-cluster: the node did not come up; logs in $state" >&2
    tail -n 20 "$state/slurmctld.log" "$state/slurmd.log" >&2 || true
    stop
    exit 1
    ;;
stop) stop ;;
*) echo "usage: ci-cluster.sh start|stop STATE" >&2; exit 2 ;;
esac
