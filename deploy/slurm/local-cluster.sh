#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, from Debian's packages
# (slurm-wlm, munge): munged, slurmctld and slurmd, sized from `slurmd -C`
# (a job asking for more CPUs than the node has would pend forever).
#
#   deploy/slurm/local-cluster.sh up      # install if needed, start, wait until the node is idle
#   deploy/slurm/local-cluster.sh env     # print `export SLURM_CONF=...` for the client commands
#   deploy/slurm/local-cluster.sh down    # stop the daemons and remove the state folder
#
# Everything lives in $QUADPIPE_SLURM_DIR (default /tmp/quadpipe-slurm):
# slurm.conf, the state, the logs and the job-completion file that
# `sacct --completion` reads (no slurmdbd here). The client commands find
# the cluster through SLURM_CONF. No cgroups: proctrack/linuxproc, task/none.
# Root only (slurmd runs jobs as their user; munged runs as `munge`).
set -euo pipefail

DIR=${QUADPIPE_SLURM_DIR:-/tmp/quadpipe-slurm}
CONF=$DIR/slurm.conf
# Ports of their own, so that this cluster does not meet another one.
CTLD_PORT=${QUADPIPE_SLURMCTLD_PORT:-16817}
SLURMD_PORT=${QUADPIPE_SLURMD_PORT:-16818}

log() { echo "local-cluster: $*"; }

install() {
  command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null && return 0
  log "installing slurm-wlm and munge"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge) \
    >"${TMPDIR:-/tmp}/quadpipe-slurm-apt.log" 2>&1 \
    || { cat "${TMPDIR:-/tmp}/quadpipe-slurm-apt.log"; exit 1; }
}

start_munge() {
  if munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; then
    return 0
  fi
  [ -s /etc/munge/munge.key ] || { mkdir -p /etc/munge; dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 2>/dev/null; }
  chown munge:munge /etc/munge/munge.key
  chmod 400 /etc/munge/munge.key
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  runuser -u munge -- /usr/sbin/munged
  mkdir -p "$DIR" && echo /run/munge/munged.pid >"$DIR/munged.ours"
  for _ in $(seq 50); do
    munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1 && return 0
    sleep 0.1
  done
  log "munged did not start"; exit 1
}

write_conf() {
  local host node
  host=$(hostname -s)
  # `slurmd -C` prints this node's line (CPUs, sockets, cores, threads, memory).
  node=$(slurmd -C | head -1 | sed "s/^NodeName=[^ ]*/NodeName=$host/")
  mkdir -p "$DIR/ctld" "$DIR/spool"
  cat >"$CONF" <<EOF
# Written by deploy/slurm/local-cluster.sh: a one-node cluster for CI.
ClusterName=quadpipe
# Over the loopback: the host name need not resolve.
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
AuthType=auth/munge
# A requeued job waits this long before it starts again (default 120 s).
AuthInfo=cred_expire=${QUADPIPE_SLURM_CRED_EXPIRE:-10}
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$DIR/ctld
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/slurmctld.log
SlurmdLogFile=$DIR/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SchedulerType=sched/backfill
SchedulerParameters=defer_batch
MinJobAge=600
KillWait=10
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/filetxt
JobCompLoc=$DIR/jobcomp.txt
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

up() {
  install
  start_munge
  if [ -f "$DIR/slurmctld.pid" ] && kill -0 "$(cat "$DIR/slurmctld.pid")" 2>/dev/null; then
    log "already up ($CONF)"; return 0
  fi
  write_conf
  slurmctld -f "$CONF" -i
  slurmd -f "$CONF"
  export SLURM_CONF=$CONF
  for _ in $(seq 120); do
    if [ "$(sinfo -h -o %T 2>/dev/null | head -1)" = idle ]; then
      log "up: $(sinfo -h -o '%P %D node(s) %c CPUs %m MB %T')"
      return 0
    fi
    sleep 0.5
  done
  log "the node did not become idle:"; sinfo -N -l || true
  tail -20 "$DIR/slurmctld.log" "$DIR/slurmd.log" || true
  exit 1
}

stop_pid() { # PIDFILE NAME
  local pid
  [ -f "$1" ] || return 0
  pid=$(cat "$1")
  kill "$pid" 2>/dev/null || return 0
  for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || return 0; sleep 0.1; done
  log "$2 ($pid) did not stop on SIGTERM: SIGKILL"; kill -9 "$pid" 2>/dev/null || true
}

down() {
  if [ -f "$CONF" ]; then
    SLURM_CONF=$CONF scancel --full --quiet --user=root 2>/dev/null || true
  fi
  stop_pid "$DIR/slurmd.pid" slurmd
  stop_pid "$DIR/slurmctld.pid" slurmctld
  # munged only when `up` started it.
  if [ -f "$DIR/munged.ours" ]; then stop_pid "$(cat "$DIR/munged.ours")" munged; fi
  rm -rf "$DIR"
  log "down"
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  env) echo "export SLURM_CONF=$CONF" ;;
  *) echo "usage: $0 up|down|env" >&2; exit 2 ;;
esac
