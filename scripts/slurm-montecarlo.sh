#!/usr/bin/env bash
# A one-node SLURM cluster on this machine that runs a sharded Monte Carlo and proves that the
# merged shards are the single-machine campaign, dataset for dataset (docs/scaling.md).
#
#   scripts/slurm-montecarlo.sh            (make test-slurm; make test runs it after cargo test)
#
# It installs Debian's slurm-wlm and munge if they are missing, starts munged, slurmctld and
# slurmd by hand (no systemd: each daemon with its own pid, log and state files under $WORK),
# submits a 4-task job array of `pdd montecarlo --shard I/4` and a merge job that depends on it
# (afterok), waits for both, runs the same campaign in one process and compares the two archives
# with `pdd compare`. Every daemon it started is stopped on exit, whatever the exit.
#
# Environment:
#   PDD                     the pdd binary (default target/release/pdd)
#   SLURM_MONTECARLO_WORK   scratch directory (default target/slurm-montecarlo); wiped each run
#   SLURM_MONTECARLO_TIMEOUT  seconds to wait for the jobs (default 600)
#   DISPERSION              the dispersion file (default data/montecarlo/reference-dispersion.json)
#
# Exit: 0 with `slurm-montecarlo: ok (...)`; 0 with `slurm-montecarlo: SKIPPED: ...` only when the
# cluster itself could not be set up (no root and no sudo, apt failed, a daemon refused to start);
# 1 when a job failed, timed out, or the merged archive differs from the single run.
set -euo pipefail

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$REPO"
PATH=$PATH:/usr/sbin:/sbin
export PATH

PDD=${PDD:-target/release/pdd}
WORK=${SLURM_MONTECARLO_WORK:-$REPO/target/slurm-montecarlo}
TIMEOUT=${SLURM_MONTECARLO_TIMEOUT:-600}
DISPERSION=${DISPERSION:-data/montecarlo/reference-dispersion.json}
N_RUNS=400
SEED=7
SHARDS=4
MUNGE_KEY=/etc/munge/munge.key

T_START=$(date +%s.%N)
say() { echo "slurm-montecarlo: $*"; }
skip() {
    say "SKIPPED: $*"
    exit 0
}
fail() {
    say "FAILED: $*" >&2
    exit 1
}
# The last lines of a daemon's log, indented, for a skip or a failure message.
log_tail() { if priv test -f "$1"; then priv tail -n "${2:-15}" "$1" | sed 's/^/    /'; else echo "    ($1 was not written)"; fi; }
secs_since() { awk -v a="$1" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }'; }

# ---------------------------------------------------------------------------------------------
# Privileges: the daemons need root (slurmd starts jobs as their owner). As root nothing is
# needed; otherwise sudo without a password, or a skip.
if [ "$(id -u)" = 0 ]; then
    priv() { "$@"; }
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    # sudo resets the environment: the SLURM commands find their configuration through SLURM_CONF.
    priv() { sudo -n env PATH="$PATH" SLURM_CONF="${SLURM_CONF:-}" "$@"; }
else
    skip "not root and no password-less sudo: munged, slurmctld and slurmd need root"
fi

[ -x "$PDD" ] || fail "no pdd binary at $PDD (make build, or set PDD)"
PDD=$(realpath "$PDD")
[ -f "$DISPERSION" ] || fail "no dispersion file $DISPERSION"
DISPERSION=$(realpath "$DISPERSION")
"$PDD" montecarlo --help >/dev/null 2>&1 || fail "$PDD has no montecarlo command"
"$PDD" merge --help >/dev/null 2>&1 || fail "$PDD has no merge command"

# ---------------------------------------------------------------------------------------------
# Debian's packages. slurm-wlm brings slurmctld, slurmd and the client commands; munge the
# authentication daemon every SLURM message is signed with.
need_install=""
for cmd in munged munge slurmctld slurmd sbatch squeue scontrol sinfo; do
    command -v "$cmd" >/dev/null 2>&1 || need_install=yes
done
if [ -n "$need_install" ]; then
    command -v apt-get >/dev/null 2>&1 || skip "slurm-wlm and munge are not installed and there is no apt-get"
    say "installing Debian's slurm-wlm and munge"
    apt_log=$(mktemp)
    if ! { priv apt-get update -qq && priv env DEBIAN_FRONTEND=noninteractive \
        apt-get install -y -qq slurm-wlm munge; } >"$apt_log" 2>&1; then
        tail -n 15 "$apt_log" | sed 's/^/    /'
        rm -f "$apt_log"
        skip "apt-get could not install slurm-wlm and munge"
    fi
    rm -f "$apt_log"
    # The packages' maintainer scripts try to start the daemons through invoke-rc.d; without an
    # init system that is refused (policy-rc.d) or fails harmlessly. This script starts its own.
fi

# ---------------------------------------------------------------------------------------------
# Processes of an earlier run that was killed before its exit trap ran: its daemons (their
# command lines name this scratch directory) and its jobs and slurmstepd (their environment has
# SLURM_CONF=$WORK/slurm.conf). Nothing of another cluster, nor this script and its callers.
CONF=$WORK/slurm.conf
RUN=$WORK/run
# munged refuses a socket or log directory below a directory that is not owned by root or munge
# ("Logfile is insecure: invalid ownership"); a scratch directory of a user who is not root is
# such a directory, so then munged's files go to a directory of their own in /tmp.
MUNGE_DIR=$WORK/munge
if [ "$(id -u)" != 0 ]; then
    MUNGE_DIR=/tmp/pddsim-slurm-munge-$(id -u)
else
    d=$(dirname "$WORK")
    while [ ! -e "$d" ]; do d=$(dirname "$d"); done
    while :; do
        case "$(stat -c %U "$d")" in root | munge) ;; *) MUNGE_DIR=/tmp/pddsim-slurm-munge-0 && break ;; esac
        [ "$d" = / ] && break
        d=$(dirname "$d")
    done
fi
MUNGE_SOCKET=$MUNGE_DIR/munge.socket
ancestors=" $$ "
p=$$
while [ "$p" -gt 1 ] 2>/dev/null; do
    p=$(awk '{ print $4 }' "/proc/$p/stat" 2>/dev/null) || break
    ancestors="$ancestors$p "
done
our_processes() {
    local d pid comm
    for d in /proc/[0-9]*; do
        pid=${d#/proc/}
        case "$ancestors" in *" $pid "*) continue ;; esac
        comm=$(cat "$d/comm" 2>/dev/null) || continue
        case "$comm" in
        munged | slurmctld | slurmd)
            case "$(tr '\0' ' ' <"$d/cmdline" 2>/dev/null)" in
            *" $WORK/"* | *"=$WORK/"* | *"=$MUNGE_DIR/"*) echo "$pid" && continue ;;
            esac
            ;;
        esac
        if priv cat "$d/environ" 2>/dev/null | tr '\0' '\n' | grep -qxF "SLURM_CONF=$CONF"; then
            echo "$pid"
        fi
    done
}
stop_pids() { # TERM, up to 10 s, then KILL
    local pid alive i
    [ -n "$*" ] || return 0
    priv kill -TERM "$@" 2>/dev/null || true
    for i in $(seq 1 50); do
        alive=""
        for pid in "$@"; do [ -d "/proc/$pid" ] && alive="$alive $pid"; done
        [ -n "$alive" ] || return 0
        sleep 0.2
    done
    # shellcheck disable=SC2086
    priv kill -KILL $alive 2>/dev/null || true
}
stale=$(our_processes | tr '\n' ' ')
if [ -n "${stale// /}" ]; then
    say "stopping the processes of an earlier run:$(for p in $stale; do printf ' %s(%s)' "$p" "$(cat "/proc/$p/comm" 2>/dev/null)"; done)"
    # shellcheck disable=SC2086
    stop_pids $stale
fi

# A fresh cluster each run: no job, node or reservation state is carried over, job ids start at 1.
# Only a directory this script made (it has the marker file) is wiped.
if [ -e "$WORK" ] && [ -n "$(ls -A "$WORK" 2>/dev/null)" ] && [ ! -f "$WORK/.slurm-montecarlo" ]; then
    fail "$WORK exists and was not made by this script: not wiping it (set SLURM_MONTECARLO_WORK)"
fi
priv rm -rf "$WORK" "$MUNGE_DIR"
mkdir -p "$WORK"/{logs,jobs,log,state,spool} "$RUN"
touch "$WORK/.slurm-montecarlo"
export SLURM_CONF=$CONF

# ---------------------------------------------------------------------------------------------
# On exit, whatever the exit: cancel the jobs, shut SLURM down, stop munged; keep the exit code.
STARTED=""
cleanup() {
    local rc=$?
    trap - EXIT INT TERM
    set +e
    if [ -n "$STARTED" ]; then
        if [ -f "$RUN/slurmctld.pid" ] && [ -d "/proc/$(cat "$RUN/slurmctld.pid")" ]; then
            # shellcheck disable=SC2046
            priv scancel --quiet $(squeue -h -o %A 2>/dev/null | sort -u) 2>/dev/null
            for _ in $(seq 1 50); do
                [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break
                sleep 0.2
            done
            # Stops slurmctld and every slurmd it knows of.
            priv scontrol shutdown >/dev/null 2>&1
        fi
        # Whatever is left (a daemon that did not stop, munged): by pid.
        # shellcheck disable=SC2046
        stop_pids $(our_processes)
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# ---------------------------------------------------------------------------------------------
# munge. Debian's munge package writes /etc/munge/munge.key (owner munge, mode 0600) when it is
# installed. munged refuses a key that is not owned by the user it runs as ("Keyfile is insecure:
# ... should be owned by UID 0" when started as root with Debian's key), so it runs as the key's
# owner: the munge user, as Debian's own service does. It refuses a socket directory without
# execute permission for all ("Socket is inaccessible"), hence 0755.
if ! priv test -f "$MUNGE_KEY"; then
    say "creating the munge key $MUNGE_KEY"
    priv mkdir -p "$(dirname "$MUNGE_KEY")"
    priv mungekey --create --keyfile="$MUNGE_KEY"
    if id munge >/dev/null 2>&1; then
        priv chown munge:munge "$MUNGE_KEY" "$(dirname "$MUNGE_KEY")"
    fi
    priv chmod 0600 "$MUNGE_KEY"
fi
MUNGE_USER=$(priv stat -c %U "$MUNGE_KEY")
priv mkdir -p "$MUNGE_DIR"
priv chown "$MUNGE_USER" "$MUNGE_DIR"
priv chmod 0755 "$MUNGE_DIR"
# Its own socket, pid, log and seed files: a munged of the machine (if any) is left alone.
STARTED=yes
if ! priv runuser -u "$MUNGE_USER" -- munged --socket="$MUNGE_SOCKET" --key-file="$MUNGE_KEY" \
    --pid-file="$MUNGE_DIR/munged.pid" --log-file="$MUNGE_DIR/munged.log" \
    --seed-file="$MUNGE_DIR/munged.seed" >"$WORK/log/munged.stderr" 2>&1; then
    log_tail "$WORK/log/munged.stderr"
    log_tail "$MUNGE_DIR/munged.log"
    skip "munged (as $MUNGE_USER) refused to start"
fi
if ! munge --socket="$MUNGE_SOCKET" -n | unmunge --socket="$MUNGE_SOCKET" >/dev/null 2>&1; then
    log_tail "$MUNGE_DIR/munged.log"
    skip "munged started but a credential does not round-trip through $MUNGE_SOCKET"
fi

# ---------------------------------------------------------------------------------------------
# slurm.conf. The node is this machine as slurmd itself sees it (slurmd -C).
NODE=$(hostname -s)
node_hw=$(slurmd -C 2>/dev/null | head -n 1 || true)
cpus=$(sed -n 's/.* CPUs=\([0-9]*\).*/\1/p' <<<"$node_hw")
mem=$(sed -n 's/.* RealMemory=\([0-9]*\).*/\1/p' <<<"$node_hw")
topology=$(grep -o 'Boards=[0-9]* SocketsPerBoard=[0-9]* CoresPerSocket=[0-9]* ThreadsPerCore=[0-9]*' <<<"$node_hw" || true)
[ -n "$cpus" ] || cpus=$(nproc)
[ -n "$mem" ] || mem=$(awk '/^MemTotal:/ { print int($2 / 1024) }' /proc/meminfo)
# Ports: SLURM's own 6817/6818 unless something else listens there (a real cluster's daemons).
port_busy() { (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
ctld_port=6817
while port_busy "$ctld_port" || port_busy $((ctld_port + 1)); do ctld_port=$((ctld_port + 2)); done
slurmd_port=$((ctld_port + 1))

cat >"$CONF" <<EOF
# Written by scripts/slurm-montecarlo.sh: a one-node cluster for one run of it.
ClusterName=pddsim
# The controller and the node are this machine. The address in parentheses is used instead of
# resolving the host name, which need not resolve (or may resolve to another interface).
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
# Every message is signed by munge; through this run's own munged, not /run/munge's.
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$MUNGE_SOCKET
# The daemons run as root (started by this script); no slurm user needs to own the state files.
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$RUN/slurmctld.pid
SlurmdPidFile=$RUN/slurmd.pid
SlurmctldLogFile=$WORK/log/slurmctld.log
SlurmdLogFile=$WORK/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
# No cgroups: without systemd there is no delegated cgroup tree for slurmd. Job processes are
# tracked through /proc (parent-child), and tasks are not bound to cores.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
# No accounting daemon (slurmdbd): sacct does not work, scontrol show job does. Each finished job
# is also written as one line to jobcomp.log, the run's lasting record.
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$WORK/log/jobcomp.log
# Finished jobs stay in scontrol show job for an hour (default 300 s), long after the run.
MinJobAge=3600
# Cores, not whole nodes, are allocated: two one-CPU array tasks run at once on two cores.
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SwitchType=switch/none
MpiDefault=none
# No mail is sent (the default /bin/mail is not installed: slurmctld logs an error without this).
MailProg=/bin/true
# A merge job whose array failed is cancelled instead of pending for ever.
DependencyParameters=kill_invalid_depend
# The node is taken into service as soon as its slurmd registers, whatever had set it DOWN.
ReturnToService=2
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$cpus ${topology} RealMemory=$mem State=UNKNOWN
PartitionName=main Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF

# ---------------------------------------------------------------------------------------------
# slurmctld and slurmd, each daemonizing itself; -f names the configuration (and this run's
# scratch directory, by which a later run finds them if this one dies without its trap).
if ! priv slurmctld -f "$CONF" >"$WORK/log/slurmctld.stderr" 2>&1; then
    log_tail "$WORK/log/slurmctld.stderr"
    log_tail "$WORK/log/slurmctld.log"
    skip "slurmctld refused to start"
fi
up=""
for _ in $(seq 1 150); do
    if scontrol ping 2>/dev/null | grep -q 'is UP'; then
        up=yes
        break
    fi
    sleep 0.2
done
if [ -z "$up" ]; then
    log_tail "$WORK/log/slurmctld.log"
    skip "slurmctld did not answer within 30 s"
fi
if ! priv slurmd -f "$CONF" -N "$NODE" >"$WORK/log/slurmd.stderr" 2>&1; then
    log_tail "$WORK/log/slurmd.stderr"
    log_tail "$WORK/log/slurmd.log"
    skip "slurmd refused to start"
fi
state=""
for _ in $(seq 1 300); do
    state=$(sinfo -h -n "$NODE" -o %T 2>/dev/null || true)
    [ "$state" = idle ] && break
    sleep 0.2
done
if [ "$state" != idle ]; then
    log_tail "$WORK/log/slurmd.log"
    log_tail "$WORK/log/slurmctld.log" 5
    skip "node $NODE is '${state:-unknown}', not idle, 60 s after slurmd started"
fi
SLURM_VERSION=$(scontrol --version | awk '{ print $2 }')
say "SLURM $SLURM_VERSION up: node $NODE ($cpus CPUs, $mem MB) idle, controller on port $ctld_port"

# ---------------------------------------------------------------------------------------------
# The jobs. The batch scripts are written out in full (docs/scaling.md has them in general form).
# Each array task runs pdd on the one CPU it was given (--threads; pdd would otherwise start a
# thread per core of the node: task/none binds nothing) and records its own run time.
q() { printf '%q' "$1"; }
cat >"$WORK/jobs/montecarlo-shard.sbatch" <<EOF
#!/bin/bash
#SBATCH --job-name=pdd-mc-shard
#SBATCH --cpus-per-task=1
#SBATCH --chdir=$REPO
#SBATCH --output=$WORK/logs/shard-%a.out
set -euo pipefail
t0=\$(date +%s.%N)
$(q "$PDD") montecarlo --dispersion $(q "$DISPERSION") --n $N_RUNS --seed $SEED \\
    --shard \$SLURM_ARRAY_TASK_ID/$SHARDS --threads \$SLURM_CPUS_PER_TASK -o $(q "$WORK")/shard-\$SLURM_ARRAY_TASK_ID.h5
echo "pdd-seconds \$(awk -v a=\$t0 -v b=\$(date +%s.%N) 'BEGIN { printf "%.2f", b - a }')"
EOF
shard_list=""
for i in $(seq 1 "$SHARDS"); do shard_list="$shard_list $(q "$WORK/shard-$i.h5")"; done
cat >"$WORK/jobs/montecarlo-merge.sbatch" <<EOF
#!/bin/bash
#SBATCH --job-name=pdd-mc-merge
#SBATCH --cpus-per-task=1
#SBATCH --chdir=$REPO
#SBATCH --output=$WORK/logs/merge.out
set -euo pipefail
t0=\$(date +%s.%N)
$(q "$PDD") merge$shard_list -o $(q "$WORK/merged.h5")
echo "pdd-seconds \$(awk -v a=\$t0 -v b=\$(date +%s.%N) 'BEGIN { printf "%.2f", b - a }')"
EOF

T_SUBMIT=$(date +%s.%N)
array_id=$(sbatch --parsable --array=1-"$SHARDS" "$WORK/jobs/montecarlo-shard.sbatch") ||
    fail "sbatch of the array was refused"
array_id=${array_id%%;*}
merge_id=$(sbatch --parsable --dependency=afterok:"$array_id" "$WORK/jobs/montecarlo-merge.sbatch") ||
    fail "sbatch of the merge job was refused"
merge_id=${merge_id%%;*}
say "submitted array job $array_id (array tasks 1-$SHARDS) and merge job $merge_id (afterok:$array_id)"

# One line per job (an array gives one line per array task) with the fields asked for.
job_lines() { scontrol show job -o "$1" 2>/dev/null || true; }
field() { grep -oE "(^| )$1=[^ ]*" <<<"$2" | head -n 1 | cut -d= -f2-; }
terminal() {
    case "$1" in
    COMPLETED | FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY | PREEMPTED | BOOT_FAIL | DEADLINE) return 0 ;;
    *) return 1 ;;
    esac
}
all_done() { # every line of job $1 in a terminal state, and $2 lines at least
    local lines n=0 line
    lines=$(job_lines "$1")
    while IFS= read -r line; do
        [ -n "$line" ] || continue
        terminal "$(field JobState "$line")" || return 1
        n=$((n + 1))
    done <<<"$lines"
    [ "$n" -ge "$2" ]
}
deadline=$(($(date +%s) + TIMEOUT))
while ! { all_done "$array_id" "$SHARDS" && all_done "$merge_id" 1; }; do
    if [ "$(date +%s)" -ge "$deadline" ]; then
        squeue
        fail "the jobs did not finish within $TIMEOUT s"
    fi
    sleep 2
done
T_JOBS=$(secs_since "$T_SUBMIT")

# ---------------------------------------------------------------------------------------------
# The record: state, start, end, run time (scontrol's, whole seconds) and pdd's own time.
echo
printf '%-10s %-12s %-10s %-19s %-19s %-8s %s\n' job what state start end elapsed "pdd [s]"
failed=""
report() { # line, label, output file
    local line=$1 what=$2 out=$3 id st pdd_s
    id=$(field JobId "$line")
    [ -n "$(field ArrayTaskId "$line")" ] && id="$(field ArrayJobId "$line")_$(field ArrayTaskId "$line")"
    st=$(field JobState "$line")
    pdd_s=$(awk '/^pdd-seconds/ { print $2 }' "$out" 2>/dev/null || true)
    printf '%-10s %-12s %-10s %-19s %-19s %-8s %s\n' "$id" "$what" "$st" "$(field StartTime "$line")" \
        "$(field EndTime "$line")" "$(field RunTime "$line")" "${pdd_s:--}"
    if [ "$st" != COMPLETED ]; then
        failed="$failed $id($st, exit $(field ExitCode "$line"))"
        if [ -f "$out" ]; then tail -n 20 "$out" | sed 's/^/    /'; fi
    fi
}
task_times=""
while IFS= read -r line; do
    [ -n "$line" ] || continue
    k=$(field ArrayTaskId "$line")
    report "$line" "shard $k/$SHARDS" "$WORK/logs/shard-$k.out"
    task_times="$task_times $k:$(awk '/^pdd-seconds/ { print $2 }' "$WORK/logs/shard-$k.out" 2>/dev/null || true)"
done < <(job_lines "$array_id" | sed -E 's/.*ArrayTaskId=([0-9]+).*/\1\t&/' | sort -n | cut -f2-)
merge_line=$(job_lines "$merge_id")
report "$merge_line" merge "$WORK/logs/merge.out"
merge_s=$(awk '/^pdd-seconds/ { print $2 }' "$WORK/logs/merge.out" 2>/dev/null || true)
echo "submit to the end of the last job: $T_JOBS s (jobcomp record: $WORK/log/jobcomp.log)"
echo
[ -z "$failed" ] || fail "job(s) did not complete:$failed"
[ -f "$WORK/merged.h5" ] || fail "the merge job completed but wrote no $WORK/merged.h5"

# ---------------------------------------------------------------------------------------------
# The same campaign in one process, on every core, and the comparison: identical or a failure.
t0=$(date +%s.%N)
"$PDD" montecarlo --dispersion "$DISPERSION" --n "$N_RUNS" --seed "$SEED" -o "$WORK/single.h5" \
    >"$WORK/logs/single.out" 2>&1 || {
    tail -n 20 "$WORK/logs/single.out" | sed 's/^/    /'
    fail "the single-machine pdd montecarlo failed"
}
single_s=$(secs_since "$t0")
echo "single pdd montecarlo --n $N_RUNS --seed $SEED: $single_s s"
set +e
"$PDD" compare "$WORK/merged.h5" "$WORK/single.h5" >"$WORK/logs/compare.out" 2>&1
compare_rc=$?
set -e
sed 's/^/    /' "$WORK/logs/compare.out" | tail -n 40
[ "$compare_rc" = 0 ] || fail "pdd compare merged.h5 single.h5 exited $compare_rc: the merged archive is not the single run's"
echo "pdd compare merged.h5 single.h5: exit 0 (every dataset identical)"

times=$(sed 's/^ //; s/ /, /g' <<<"$task_times")
say "ok (SLURM $SLURM_VERSION; array job $array_id, $SHARDS shards of $N_RUNS runs, pdd per shard [s] $times; merge job $merge_id ${merge_s:-?} s; jobs $T_JOBS s; merged == single ($single_s s); script $(secs_since "$T_START") s)"
