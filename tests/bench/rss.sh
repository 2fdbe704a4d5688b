#!/usr/bin/env bash
# RSS of a long asynchronous distributed run (peak RSS must stay flat).
#
# Starts `learner --async --local-actors 2` with a budget it cannot finish, samples VmRSS/VmHWM of
# the learner and of each actor (its child processes) from /proc/PID/status every INTERVAL seconds
# for DURATION seconds, then stops the run with SIGTERM and prints first/last/max RSS per process.
#
#   tests/bench/rss.sh [DURATION_S=600] [INTERVAL_S=10] [ENV=corridor-l20] [OUT_DIR=runs/bench-rss]
#
# Output: OUT_DIR/rss.csv (t_s,pid,role,vmrss_kib,vmhwm_kib) and a summary table on stdout:
# first sample (t=0, before the model exists), at 60 s (warm), last, max, VmHWM and when it was
# last raised. Flat = last ≈ at60s and VmHWM not raised after the first minute.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
DURATION="${1:-600}"
INTERVAL="${2:-10}"
ENV_ID="${3:-corridor-l20}"
OUT="${4:-$ROOT/runs/bench-rss}"
LEARNER="${LEARNER:-$ROOT/target/release/learner}"
export RAYON_NUM_THREADS="${RAYON_NUM_THREADS:-1}"

rm -rf "$OUT"; mkdir -p "$OUT"
"$LEARNER" --env "$ENV_ID" --algo soap --seed 1 --quiet --async --max-policy-lag 4 \
  --listen 127.0.0.1:0 --local-actors 2 --actor-envs 8 --set ppo.n_envs=16 \
  --total-steps 1000000000 --run-dir "$OUT/run" >"$OUT/learner.log" 2>&1 &
LPID=$!
trap 'kill -TERM $LPID 2>/dev/null || true' EXIT

kib() { awk -v k="$2" '$1==k":" {print $2}' "/proc/$1/status" 2>/dev/null || true; }
echo "t_s,pid,role,vmrss_kib,vmhwm_kib" >"$OUT/rss.csv"
start=$(date +%s)
while :; do
  t=$(( $(date +%s) - start ))
  kill -0 "$LPID" 2>/dev/null || { echo "learner exited early" >&2; break; }
  echo "$t,$LPID,learner,$(kib $LPID VmRSS),$(kib $LPID VmHWM)" >>"$OUT/rss.csv"
  for c in $(cat /proc/$LPID/task/*/children 2>/dev/null); do
    echo "$t,$c,actor,$(kib $c VmRSS),$(kib $c VmHWM)" >>"$OUT/rss.csv"
  done
  [ "$t" -ge "$DURATION" ] && break
  sleep "$INTERVAL"
done
"$LEARNER" status --connect "http://$(cat "$OUT/run/listen.addr")" --json >"$OUT/status.json" 2>/dev/null || true
kill -TERM "$LPID" 2>/dev/null || true
# Give the learner 30 s to write its final checkpoint and exit; report if it does not.
for _ in $(seq 300); do kill -0 "$LPID" 2>/dev/null || break; sleep 0.1; done
if kill -0 "$LPID" 2>/dev/null; then
  echo "NOTE: learner $LPID still running 30 s after SIGTERM; killed with SIGKILL" | tee -a "$OUT/learner.log"
  kill -KILL "$LPID" 2>/dev/null || true
fi
wait "$LPID" 2>/dev/null || true
trap - EXIT

echo "RSS over ${DURATION}s async run ($ENV_ID, 2 actors x 8 envs), sampled every ${INTERVAL}s (MiB):"
awk -F, 'NR>1 && $4!="" {
  k=$3"-"$2; if (!(k in first)) {first[k]=$4; order[++m]=k}
  if ($1>=60 && !(k in warm)) warm[k]=$4
  last[k]=$4; if ($4>max[k]) max[k]=$4; if ($5>hwm[k]) {hwm[k]=$5; hwm_t[k]=$1}; n[k]++ }
  END { printf "%-16s %8s %8s %8s %8s %8s %10s %8s %s\n","process","first","at60s","last","max","VmHWM","VmHWM@s","samples","last-at60s";
        for (i=1;i<=m;i++){k=order[i]; printf "%-16s %8.1f %8.1f %8.1f %8.1f %8.1f %10d %8d %+8.1f\n",k,first[k]/1024,warm[k]/1024,last[k]/1024,max[k]/1024,hwm[k]/1024,hwm_t[k],n[k],(last[k]-warm[k])/1024} }' "$OUT/rss.csv"
[ -f "$OUT/status.json" ] && echo "final status: $(head -c 600 "$OUT/status.json")"
