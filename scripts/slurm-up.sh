#!/usr/bin/env bash
# A one-node Slurm on this machine for CI and tests (docs/design.md, "Sweeps and scale-out"):
# Debian's munge, slurmctld and slurmd (package slurm-wlm), accounting off, one partition
# `local` holding this host with the CPUs and memory `slurmd -C` finds, and srun's PMIx for
# MPI ranks (Debian's Slurm loads libpmix.so, which only libpmix-dev installs). Installs the
# packages if missing, writes /etc/slurm/slurm.conf, starts the daemons and waits until
# `sinfo` shows the node idle; safe to run again (a node already idle is left as it is).
# Not for a real cluster: there the site's Slurm is used as it is.
set -euo pipefail

PARTITION=local
CONF=/etc/slurm/slurm.conf
LOGS=/var/log/slurm
WAIT_SECONDS=120 # the longest the node may take to register

# root: it writes $CONF and starts the daemons (as setup.sh, through sudo when not root)
[ "$(id -u)" -eq 0 ] || exec sudo bash "$0" "$@"

node_state() { sinfo -h -p "$PARTITION" -o %t 2>/dev/null | head -n1; }

PACKAGES=(slurm-wlm munge libpmix-dev)
installed() {
    for package in "$@"; do
        dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q ' installed$' || return 1
    done
}
if ! installed "${PACKAGES[@]}"; then
    echo "slurm-up: installing Debian's ${PACKAGES[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        "${PACKAGES[@]}" >/dev/null
fi

if [ -f "$CONF" ] && [ "$(node_state)" = idle ]; then
    echo "slurm-up: partition $PARTITION is up: $(sinfo -h -p "$PARTITION" -o '%n %c CPUs %t')"
    exit 0
fi

host=$(hostname -s)
# The node as slurmd sees it (CPUs, sockets, cores, memory), addressed on loopback.
node=$(slurmd -C | head -n1)
mkdir -p /etc/slurm "$LOGS" /var/lib/slurm/slurmctld /var/lib/slurm/slurmd
cat >"$CONF" <<EOF
# Written by heapfoam's scripts/slurm-up.sh: a one-node Slurm, accounting off.
ClusterName=heapfoam
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
# Finished jobs stay in squeue this long [s]: the job status without accounting
# (slurm-status-command: squeue) needs at least 3 times the first status check's delay.
MinJobAge=300
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
StateSaveLocation=/var/lib/slurm/slurmctld
SlurmdSpoolDir=/var/lib/slurm/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=$LOGS/slurmctld.log
SlurmdLogFile=$LOGS/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=$PARTITION Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

# Stop daemons an earlier run left (by their pid files), then start munged, slurmctld, slurmd.
for pidfile in /run/slurmd.pid /run/slurmctld.pid /run/munge/munged.pid; do
    if [ -s "$pidfile" ] && kill -0 "$(cat "$pidfile")" 2>/dev/null; then
        pid=$(cat "$pidfile")
        kill "$pid"
        while kill -0 "$pid" 2>/dev/null; do sleep 0.2; done
    fi
done
install -d -o munge -g munge -m 0755 /run/munge
runuser -u munge -- /usr/sbin/munged
slurmctld -c  # -c: a clean start, no jobs saved by an earlier run
slurmd

deadline=$((SECONDS + WAIT_SECONDS))
until [ "$(node_state)" = idle ]; do
    if [ $SECONDS -ge $deadline ]; then
        echo "slurm-up: node $host not idle after ${WAIT_SECONDS} s (state: $(node_state))" >&2
        tail -n 20 "$LOGS/slurmctld.log" "$LOGS/slurmd.log" >&2 || true
        exit 1
    fi
    sleep 0.5
done
echo "slurm-up: partition $PARTITION is up: $(sinfo -h -p "$PARTITION" -o '%n %c CPUs %t')"
