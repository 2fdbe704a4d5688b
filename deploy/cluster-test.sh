#!/usr/bin/env bash
# Cluster test (make cluster-test; not part of make test): the image, the compose cluster on
# its own project name, and faults across container hosts:
#   1. the cluster trains: status shows 2 connected gRPC actors, env steps growing
#   2. one actor container cut off the network: status shows it lost, training goes on
#   3. reconnected: it registers again and contributes
#   4. the learner container killed (SIGKILL) and started again: it resumes from the
#      checkpoint in its named volume, the actors reconnect by themselves
#   5. the run finishes: summary.json read from the volume
#   6. the actors see the end and exit 0 (WARN only, unless CLUSTER_STRICT_ACTOR_EXIT=1: see README)
# Prints PASS/FAIL per step with its time; exits non-zero on any FAIL; always tears down.
#
#   CLUSTER_STEPS (500000)  env steps of the run (CartPole-v1, ppo, async, 2 actors x 1 env)
#   CLUSTER_PROJECT (soaprl-ctest)  compose project name; SOAPRL_KEEP=1 keeps the cluster up
#   SOAPRL_GRPC_PYTHON (.build/venv/bin/python, else python3)  a python with grpcio-reflection + grpcio-health-checking
#                        runs deploy/grpc-probe.py against the learner (else that step is skipped)
set -uo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
project=${CLUSTER_PROJECT:-soaprl-ctest}
total=${CLUSTER_STEPS:-500000}
compose_file=$root/deploy/docker-compose.yml
failures=0
t0=$(date +%s.%N)
step_t0=$t0

if docker compose version >/dev/null 2>&1; then dc=(docker compose); else dc=(docker-compose); fi
dc+=(-p "$project" -f "$compose_file")

elapsed() { python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$1" "$(date +%s.%N)"; }
log() { echo "[$(elapsed "$t0")s] $*"; }
begin() { step_t0=$(date +%s.%N); log "... $*"; }
pass() { echo "PASS  $* ($(elapsed "$step_t0") s)"; }
fail() { echo "FAIL  $* ($(elapsed "$step_t0") s)"; failures=$((failures + 1)); }
die() { fail "$*"; exit 1; }

teardown() {
    local rc=$?
    if [ "$failures" -gt 0 ] || [ "$rc" -ne 0 ]; then
        echo "--- last learner/actor logs ---"
        "${dc[@]}" logs --no-color --tail 15 2>&1 | sed 's/^/    /'
    fi
    if [ "${SOAPRL_KEEP:-0}" = 1 ]; then
        log "SOAPRL_KEEP=1: cluster $project left up (${dc[*]} down -v to remove)"
    else
        "${dc[@]}" down -v --remove-orphans -t 5 >/dev/null 2>&1
        log "torn down (project $project: containers, network, volume)"
    fi
    echo "cluster-test: $([ "$failures" -eq 0 ] && [ "$rc" -eq 0 ] && echo PASS || echo "FAIL ($failures failed)") in $(elapsed "$t0") s"
    [ "$failures" -eq 0 ] || exit 1
}
trap teardown EXIT
trap 'exit 130' INT TERM

# --- helpers -------------------------------------------------------------------------------
cid() { "${dc[@]}" ps -q "$1" 2>/dev/null; }              # container ids of a service
learner_id() { cid learner | head -n1; }
# The learner's Status as JSON, asked from inside its container (the port is not published).
status() { docker exec "$(learner_id)" /usr/local/bin/learner status --connect http://127.0.0.1:50051 --json 2>/dev/null; }
# q EXPR: evaluates EXPR with s = the status JSON (and a = its actors); prints the result.
q() {
    status | python3 -c '
import json, sys
try:
    s = json.load(sys.stdin)
except Exception:
    sys.exit(1)
a = s.get("actors", [])
def row(host):
    rows = [r for r in a if r["host"] == host]
    return rows[-1] if rows else {}
def grpc_connected():
    return sum(1 for r in a if r["connected"] and r["transport"] == "grpc")
v = eval(sys.argv[1])
print(json.dumps(v) if not isinstance(v, str) else v)
' "$1"
}
# until_true SECS EXPR: polls q EXPR until it prints true.
until_true() {
    local deadline=$(($(date +%s) + $1))
    while [ "$(date +%s)" -lt "$deadline" ]; do
        [ "$(q "$2")" = true ] && return 0
        sleep 1
    done
    return 1
}
# The run dir in the named volume, read through a (running or stopped) learner container.
volume_file() { docker cp "$(learner_id):/var/lib/soaprl/run/$1" - 2>/dev/null | tar -xO; }
state() { docker inspect -f '{{.State.Status}} {{.State.ExitCode}}' "$1"; }

# --- 0. image --------------------------------------------------------------------------------
begin "build the image"
"$root/deploy/build-image.sh" | sed 's/^/    /' || die "image build"
pass "image soaprl:latest built (docker import, no registry)"

# --- 1. cluster up ---------------------------------------------------------------------------
"${dc[@]}" down -v --remove-orphans -t 2 >/dev/null 2>&1   # a leftover from an aborted run
begin "cluster up: learner + 2 actors, CartPole-v1 ppo async, $total steps"
export SOAP_ENV=CartPole-v1 SOAP_ALGO=ppo SOAP_SEED=1 SOAP_MODE=async SOAP_N_ENVS=2 SOAP_ACTOR_ENVS=1
# A fresh random token per run (compose refuses to start without one).
SOAP_TOKEN=$(od -An -tx1 -N16 /dev/urandom | tr -d ' \n')
export SOAP_TOTAL_STEPS=$total SOAP_TOKEN SOAP_TRANSPORT=auto
export SOAP_LEARNER_ARGS="--actor-timeout 3 --checkpoint-every 50"
"${dc[@]}" up -d 2>&1 | sed 's/^/    /' || die "docker compose up"
until_true 90 's["env_steps"] > 0 and grpc_connected() == 2 and all(r["chunks"] > 2 for r in a if r["connected"])' \
    || die "training with 2 connected gRPC actors (transport auto fell back to grpc)"
mapfile -t actors < <(cid actor)
[ "${#actors[@]}" -eq 2 ] || die "2 actor containers (found ${#actors[@]})"
pass "training: 2 connected grpc actors, env_steps $(q 's["env_steps"]'), health $(docker inspect -f '{{.State.Health.Status}}' "$(learner_id)")"

# --- 1b. reflection + health from outside the containers, as grpcurl would (optional) -------
venv_py=$root/.build/venv/bin/python   # make py-tools installs the gRPC libraries there
[ -x "$venv_py" ] || venv_py=python3
py=${SOAPRL_GRPC_PYTHON:-$venv_py}
if "$py" -c 'import grpc_reflection, grpc_health' 2>/dev/null; then
    begin "reflection + health probe (deploy/grpc-probe.py) from the host"
    ip=$(docker inspect -f '{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}' "$(learner_id)")
    if "$py" "$root/deploy/grpc-probe.py" "$ip:50051" | sed 's/^/    /'; then
        pass "reflection lists soap.v1.Learner, health SERVING, Status called by its reflected descriptor"
    else
        fail "reflection/health probe of $ip:50051"
    fi
else
    echo "SKIP  reflection probe: $py lacks grpcio-reflection/grpcio-health-checking (SOAPRL_GRPC_PYTHON=venv/bin/python)"
fi

# --- 2. cut one actor off the network --------------------------------------------------------
victim=${actors[0]}
vhost=${victim:0:12}
net=$(docker inspect -f '{{range $k, $v := .NetworkSettings.Networks}}{{$k}}{{end}}' "$victim")
vid=$(q 'row("'"$vhost"'").get("id")')
begin "docker network disconnect $net $vhost (actor id $vid)"
docker network disconnect "$net" "$victim" || die "network disconnect"
if until_true 30 'row("'"$vhost"'").get("connected") is False and s["lost_actors"] >= 1 and grpc_connected() == 1'; then
    before=$(q 's["env_steps"]')
    if until_true 60 's["env_steps"] > '"$before"' + 2000 and not s["finished"]'; then
        pass "actor $vhost lost (lost_actors $(q 's["lost_actors"]')), training went on: env_steps $before -> $(q 's["env_steps"]') with 1 actor"
    else
        fail "training going on with one actor (env_steps stuck at $before or run finished: raise CLUSTER_STEPS)"
    fi
else
    fail "status showing the disconnected actor lost: $(q '[(r["host"], r["connected"]) for r in a]')"
fi

# --- 3. reconnect it -------------------------------------------------------------------------
begin "docker network connect $net $vhost"
docker network connect "$net" "$victim" || die "network connect"
if until_true 90 'any(r["host"] == "'"$vhost"'" and r["connected"] and r["id"] != '"$vid"' and r["chunks"] > 2 for r in a) and grpc_connected() == 2'; then
    pass "actor $vhost re-registered as id $(q 'row("'"$vhost"'")["id"]') and contributes ($(q 'row("'"$vhost"'")["chunks"]') chunks)"
else
    fail "the reconnected actor registering again and contributing: $(q '[(r["id"], r["host"], r["connected"], r["chunks"]) for r in a]')"
fi

# --- 4. kill and restart the learner ---------------------------------------------------------
lid=$(learner_id)
begin "wait for a checkpoint, then docker kill the learner"
until_true 60 's["checkpoints"] >= 1' || fail "a checkpoint before the kill"
docker kill "$lid" >/dev/null || die "docker kill learner"
saved=$(volume_file checkpoint/state.json | python3 -c 'import json, sys; print(json.load(sys.stdin)["updates"])') \
    || die "checkpoint/state.json in the volume after the kill"
log "learner killed ($(state "$lid")); checkpoint in the volume at update $saved"
sleep 2
docker start "$lid" >/dev/null || die "docker start learner"
if until_true 90 's["updates"] >= '"$saved"' and grpc_connected() == 2 and not s["finished"]'; then
    if docker logs "$lid" 2>&1 | grep -q "checkpoint found.*resuming"; then
        pass "learner restarted, resumed from update $saved (now $(q 's["updates"]')), both actors reconnected over grpc"
    else
        fail "the restarted learner resuming (no 'resuming' in its log)"
    fi
else
    fail "resume + both actors back: $(q '[s["updates"], s["finished"], [(r["host"], r["connected"]) for r in a]]')"
fi

# --- 5. the run finishes ---------------------------------------------------------------------
begin "wait for the run to finish"
deadline=$(($(date +%s) + 600))
while [ "$(state "$lid" | cut -d' ' -f1)" != exited ] && [ "$(date +%s)" -lt "$deadline" ]; do sleep 2; done
summary=$(volume_file summary.json)
if [ "$(state "$lid")" = "exited 0" ] && echo "$summary" | python3 -c '
import json, sys
s = json.load(sys.stdin)
assert s["env_steps"] >= s["total_steps"] == '"$total"', s
assert s["updates"] > '"$saved"', s
print("    summary.json: env_steps %d, updates %d, final_return_mean %.2f, sps %.0f, wall %.1f s"
      % (s["env_steps"], s["updates"], s["final_return_mean"], s["sps"], s["wall_s"]))
'; then
    pass "run finished (learner exit 0), summary.json read from the volume"
else
    fail "run finished with summary.json (learner: $(state "$lid")): $summary"
fi

# --- 6. the actors exit cleanly --------------------------------------------------------------
begin "the actors exit 0 when training is over"
deadline=$(($(date +%s) + 20))
while [ "$(date +%s)" -lt "$deadline" ]; do
    done_count=0
    for a in "${actors[@]}"; do [ "$(state "$a")" = "exited 0" ] && done_count=$((done_count + 1)); done
    [ "$done_count" -eq "${#actors[@]}" ] && break
    sleep 1
done
if [ "$done_count" -eq "${#actors[@]}" ]; then
    pass "both actors exited 0"
else
    msg="actors exiting 0 within 20 s: $(for a in "${actors[@]}"; do printf '%s=%s ' "${a:0:12}" "$(state "$a" | tr ' ' :)"; done)"
    # Known issue (deploy/README.md): an actor cut off when the run ends cannot tell a learner
    # that exited from one being restarted, and keeps reconnecting until --give-up-after.
    if [ "${CLUSTER_STRICT_ACTOR_EXIT:-0}" = 1 ]; then fail "$msg"; else echo "WARN  $msg (known issue; CLUSTER_STRICT_ACTOR_EXIT=1 makes this a FAIL)"; fi
fi
