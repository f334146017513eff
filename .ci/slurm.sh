#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine, in a temporary folder, for the Slurm
# executor's test (and for a developer who wants to try it).
#
#   .ci/slurm.sh up DIR     install slurm-wlm + munge if missing (root only), write DIR/slurm.conf
#                           (one node from `slurmd -C`, select/cons_tres, no accounting
#                           database), start munged, slurmctld and slurmd; prints the line
#                           `export SLURM_CONF=DIR/slurm.conf` to use it
#   .ci/slurm.sh down DIR   stop the three daemons by their pid files
#
# Everything (keys, sockets, state, logs, pid files) lives under DIR; nothing in /etc is changed.
# The daemons run as the calling user. Exit status 3: Slurm cannot start here (the reason is
# printed), so a caller can skip with that reason instead of failing.
set -euo pipefail
cmd="${1:?usage: slurm.sh up|down DIR}"
dir="$(mkdir -p "${2:?usage: slurm.sh up|down DIR}" && cd "$2" && pwd)"

down() {
    for name in slurmd slurmctld munged; do
        if [[ -s "$dir/$name.pid" ]]; then
            kill "$(cat "$dir/$name.pid")" 2>/dev/null || true
        fi
    done
    # slurmd and slurmctld remove their pid files on exit; wait for them briefly.
    for _ in $(seq 1 50); do
        alive=0
        for name in slurmd slurmctld munged; do
            if [[ -s "$dir/$name.pid" ]] && kill -0 "$(cat "$dir/$name.pid")" 2>/dev/null; then
                alive=1
            fi
        done
        [[ $alive == 0 ]] && break
        sleep 0.1
    done
}

if [[ $cmd == down ]]; then
    down
    exit 0
fi

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    if [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null; then
        (timeout 300 apt-get update -qq && timeout 900 apt-get install -y -qq slurm-wlm munge) \
            >"$dir/apt.log" 2>&1 || { echo "slurm: could not install slurm-wlm and munge (see $dir/apt.log)"; exit 3; }
    else
        echo "slurm: slurm-wlm and munge are not installed (apt-get install slurm-wlm munge)"
        exit 3
    fi
fi

user="$(id -un)"
mkdir -p "$dir/state" "$dir/spool" "$dir/munge" "$dir/log"
chmod 700 "$dir/munge"
if [[ ! -s "$dir/munge/munge.key" ]]; then
    dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
    chmod 400 "$dir/munge/munge.key"
fi
munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
    --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" --seed-file="$dir/munge/seed" \
    || { echo "slurm: munged did not start (see $dir/log/munged.log)"; exit 3; }

node="$(slurmd -C | head -1)"
name="$(sed -n 's/^NodeName=\([^ ]*\).*/\1/p' <<<"$node")"
port_base=$(( 17000 + RANDOM % 2000 ))
cat >"$dir/slurm.conf" <<CONF
ClusterName=gaitcast-ci
SlurmctldHost=$name(127.0.0.1)
SlurmUser=$user
SlurmdUser=$user
SlurmctldPort=$port_base
SlurmdPort=$(( port_base + 1 ))
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool/%n
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=600
KillWait=5
MaxArraySize=10001
$(sed 's/ UpTime=.*//' <<<"$node" | head -1) NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=debug Nodes=$name Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$dir/slurm.conf"
slurmctld -f "$SLURM_CONF" || { echo "slurm: slurmctld did not start (see $dir/log/slurmctld.log)"; down; exit 3; }
slurmd -f "$SLURM_CONF" -N "$name" || { echo "slurm: slurmd did not start (see $dir/log/slurmd.log)"; down; exit 3; }
for _ in $(seq 1 100); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
        echo "export SLURM_CONF=$SLURM_CONF"
        exit 0
    fi
    sleep 0.2
done
echo "slurm: the node did not come up (sinfo: $(sinfo -h 2>&1 | head -1); see $dir/log)"
down
exit 3
