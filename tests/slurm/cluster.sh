#!/usr/bin/env bash
# A one-node Slurm cluster on this machine for the tests: munged (as the munge user, with the
# key Debian's package creates), slurmctld and slurmd on free loopback ports, everything under
# DIR. `cluster.sh start DIR` prints `export SLURM_CONF=DIR/slurm.conf`; `cluster.sh stop DIR`
# stops every daemon it started, by pid. Where Slurm cannot start, it exits non-zero with
# Slurm's own log.
set -euo pipefail
cmd="$1"; dir="$(mkdir -p "$2" && cd "$2" && pwd)"

free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

stop() {
  for d in slurmd slurmctld munged; do
    if [ -f "$dir/$d.pid" ]; then
      pid="$(cat "$dir/$d.pid")"
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -9 "$pid" 2>/dev/null || true
      rm -f "$dir/$d.pid"
    fi
  done
}

start() {
  local node; node="$(hostname)"
  mkdir -p "$dir/state" "$dir/spool" "$dir/munge"
  # munged runs as the munge user: it must be able to reach its folder through DIR's parents.
  local up="$dir"; while [ "$up" != / ]; do chmod o+x "$up" 2>/dev/null || true; up="$(dirname "$up")"; done
  chown munge:munge "$dir/munge"; chmod 700 "$dir/munge"
  # munged of our own, on a socket under DIR, so that no system daemon is touched.
  runuser -u munge -- /usr/sbin/munged --socket="$dir/munge/munge.socket" --pid-file="$dir/munge/munged.pid" \
    --log-file="$dir/munge/munged.log" --seed-file="$dir/munge/munged.seed" --force
  for _ in $(seq 1 50); do [ -s "$dir/munge/munged.pid" ] && break; sleep 0.1; done
  cp "$dir/munge/munged.pid" "$dir/munged.pid"
  cat > "$dir/slurm.conf" <<CONF
ClusterName=vgltest
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/jobcomp.log
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
MinJobAge=3600
KillWait=2
OverTimeLimit=0
InactiveLimit=0
NodeName=$node NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=$(( $(free -m | awk '/^Mem:/{print $2}') - 512 )) State=UNKNOWN
PartitionName=vgl Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF="$dir/slurm.conf"
  /usr/sbin/slurmctld -D -f "$SLURM_CONF" >"$dir/slurmctld.out" 2>&1 &
  echo $! > "$dir/slurmctld.pid.launcher"
  /usr/sbin/slurmd -D -f "$SLURM_CONF" >"$dir/slurmd.out" 2>&1 &
  echo $! > "$dir/slurmd.pid.launcher"
  for _ in $(seq 1 150); do  # up to 15 s for the node to be idle
    if sinfo -h -o '%T' 2>/dev/null | grep -q idle; then
      cp "$dir/slurmctld.pid.launcher" "$dir/slurmctld.pid"; cp "$dir/slurmd.pid.launcher" "$dir/slurmd.pid"
      echo "export SLURM_CONF=$SLURM_CONF"; return 0
    fi
    sleep 0.1
  done
  echo "cluster.sh: Slurm did not come up; its logs:" >&2
  tail -n 20 "$dir"/slurmctld.log "$dir"/slurmd.log "$dir"/slurmctld.out "$dir"/slurmd.out "$dir/munge/munged.log" >&2 || true
  cp "$dir/slurmctld.pid.launcher" "$dir/slurmctld.pid"; cp "$dir/slurmd.pid.launcher" "$dir/slurmd.pid"
  stop
  return 1
}

case "$cmd" in
  start) start ;;
  stop) stop ;;
  *) echo "usage: cluster.sh start|stop DIR" >&2; exit 2 ;;
esac
