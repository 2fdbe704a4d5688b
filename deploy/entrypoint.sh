#!/bin/sh
# soaprl-entrypoint: the image's entrypoint (POSIX sh; the image has dash and nothing else).
#   soaprl-entrypoint learner [extra learner flags]   train; resume when the run dir has a checkpoint
#   soaprl-entrypoint actor   [extra actor flags]     act for the learner at $SOAP_LEARNER
#   soaprl-entrypoint learner status --json           any other learner/actor command line as is
# Settings come from the environment (docker-compose.yml and deploy/k8s/ set them):
#   SOAP_ENV, SOAP_ALGO, SOAP_SEED, SOAP_MODE (sync|async), SOAP_N_ENVS, SOAP_TOTAL_STEPS,
#   SOAP_RUN_DIR, SOAP_LISTEN, SOAP_LEARNER_ARGS;  SOAP_LEARNER, SOAP_ACTOR_ENVS, SOAP_TRANSPORT,
#   SOAP_ACTOR_ARGS;  SOAP_TOKEN is read by both binaries themselves.
set -eu
role=${1:-learner}
[ $# -gt 0 ] && shift

case "$role" in
learner)
    case "${1:-}" in
    status | help | --help | -h | --version | -V) exec /usr/local/bin/learner "$@" ;;
    esac
    dir=${SOAP_RUN_DIR:-/var/lib/soaprl/run}
    mode=${SOAP_MODE:-sync}
    case "$mode" in
    sync | async) ;;
    *) echo "soaprl-entrypoint: SOAP_MODE must be sync or async, not '$mode'" >&2; exit 2 ;;
    esac
    # The serving flags are not part of the checkpoint, so they are given on a resume too.
    # shellcheck disable=SC2086 # SOAP_LEARNER_ARGS is a list of flags, split on purpose
    set -- --listen "${SOAP_LISTEN:-0.0.0.0:50051}" "--$mode" ${SOAP_LEARNER_ARGS:-} "$@"
    if [ -n "${SOAP_TOTAL_STEPS:-}" ]; then
        set -- --total-steps "$SOAP_TOTAL_STEPS" "$@"
    fi
    # checkpoint.old alone means a crash between the checkpoint's renames: the learner falls
    # back to it, so it counts as a checkpoint too.
    if [ -f "$dir/checkpoint/state.json" ] || [ -f "$dir/checkpoint.old/state.json" ]; then
        echo "soaprl-entrypoint: checkpoint found in $dir: resuming" >&2
        exec /usr/local/bin/learner --resume "$dir" "$@"
    fi
    echo "soaprl-entrypoint: no checkpoint in $dir: starting a new run" >&2
    if [ -n "${SOAP_N_ENVS:-}" ]; then
        set -- --set "ppo.n_envs=$SOAP_N_ENVS" "$@"
    fi
    exec /usr/local/bin/learner --run-dir "$dir" --env "${SOAP_ENV:-corridor-l20}" \
        --algo "${SOAP_ALGO:-soap}" --seed "${SOAP_SEED:-1}" "$@"
    ;;
actor)
    # shellcheck disable=SC2086
    exec /usr/local/bin/actor --connect "http://${SOAP_LEARNER:-learner:50051}" \
        --envs "${SOAP_ACTOR_ENVS:-1}" --transport "${SOAP_TRANSPORT:-auto}" ${SOAP_ACTOR_ARGS:-} "$@"
    ;;
*)
    echo "soaprl-entrypoint: the first argument must be learner or actor, not '$role'" >&2
    exit 2
    ;;
esac
