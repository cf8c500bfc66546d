#!/usr/bin/env bash
# A one-node Slurm on localhost for the Slurm integration tests (Debian's slurm-wlm 22.05).
# Run as root. Idempotent: does nothing when the node is already up and idle.
set -euo pipefail

CONF_DIR=/etc/slurm
CONF=$CONF_DIR/slurm.conf
WAIT_S=${SLURM_UP_WAIT_S:-60}

die() { echo "slurm-up: $*" >&2; exit 1; }

[ "$(id -u)" = 0 ] || die "must run as root (it installs packages and starts daemons)"

node=$(hostname -s)

node_idle() {
    command -v sinfo >/dev/null 2>&1 || return 1
    local state
    state=$(sinfo -h -n "$node" -o '%t' 2>/dev/null | head -n1) || return 1
    [ "$state" = idle ] || [ "$state" = mix ] || [ "$state" = alloc ]
}

if node_idle && pgrep -x slurmctld >/dev/null && pgrep -x slurmd >/dev/null; then
    echo "slurm-up: node $node already up"
    exit 0
fi

if ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
    echo "slurm-up: installing slurm-wlm and munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y slurm-wlm munge >/dev/null 2>&1 \
        || { apt-get update >/dev/null && apt-get install -y slurm-wlm munge >/dev/null; } \
        || die "apt-get install slurm-wlm munge failed"
fi

# Munge: a key owned by munge, mode 400.
if [ ! -s /etc/munge/munge.key ]; then
    mkdir -p /etc/munge
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
fi
chown munge:munge /etc/munge/munge.key
chmod 400 /etc/munge/munge.key
mkdir -p /run/munge /var/log/munge /var/lib/munge
chown munge:munge /run/munge /var/log/munge /var/lib/munge
if ! pgrep -x munged >/dev/null; then
    su -s /bin/sh munge -c munged 2>/dev/null || runuser -u munge -- munged \
        || die "munged did not start (see /var/log/munge/munged.log)"
fi

# A one-node cluster: this host, all its cores, a bit less memory than it has.
cpus=$(nproc)
mem=$(free -m | awk '/^Mem:/ { printf "%d", $2 * 0.9 }')
mkdir -p "$CONF_DIR" /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
chown slurm:slurm /var/spool/slurmctld /var/log/slurm 2>/dev/null || true
cat > "$CONF.new" <<CONF
# Written by ci/slurm-up.sh: one node on localhost, no accounting.
ClusterName=drumcal
SlurmctldHost=$node
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmdSpoolDir=/var/spool/slurmd
StateSaveLocation=/var/spool/slurmctld
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SchedulerParameters=defer_batch=0
MinJobAge=300
KillWait=5
InactiveLimit=0
NodeName=$node CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
mv "$CONF.new" "$CONF"

if ! pgrep -x slurmctld >/dev/null; then
    slurmctld || die "slurmctld did not start (see /var/log/slurm/slurmctld.log)"
fi
if ! pgrep -x slurmd >/dev/null; then
    slurmd || die "slurmd did not start (see /var/log/slurm/slurmd.log)"
fi

for _ in $(seq "$WAIT_S"); do
    if node_idle; then
        echo "slurm-up: node $node idle ($cpus cpus, ${mem} MB)"
        exit 0
    fi
    # A node left down by an earlier run comes back with an explicit resume.
    scontrol update nodename="$node" state=resume >/dev/null 2>&1 || true
    sleep 1
done
sinfo >&2 || true
die "node $node not idle after ${WAIT_S}s (see /var/log/slurm/slurmctld.log and slurmd.log)"
