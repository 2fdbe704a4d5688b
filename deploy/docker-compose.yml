# soap-rl local cluster: one learner and N actors (2 by default) on a private bridge network;
# trajectories and weights go over gRPC between the containers (separate IPC namespaces, so the
# actors' `--transport auto` falls back to gRPC). The image comes from deploy/build-image.sh
# (`make image`); nothing is pulled.
#
#   docker-compose -f deploy/docker-compose.yml up -d               # or: make cluster-up
#   SOAP_N_ENVS=4 docker-compose -f deploy/docker-compose.yml up -d --scale actor=4
#   docker-compose -f deploy/docker-compose.yml exec learner learner status --connect http://127.0.0.1:50051
#   docker-compose -f deploy/docker-compose.yml down -v             # -v also deletes the run volume
#
# Settings (environment of the shell running docker-compose, or deploy/.env):
#   SOAP_ENV (corridor-l20), SOAP_ALGO (soap), SOAP_SEED (1), SOAP_MODE (async|sync, default async:
#   a lost actor does not stall training), SOAP_N_ENVS (learner envs = actors x SOAP_ACTOR_ENVS,
#   default 2), SOAP_ACTOR_ENVS (1), SOAP_TOTAL_STEPS (empty: the env's paper budget),
#   SOAP_LEARNER_ARGS (more learner flags, e.g. --actor-timeout 3), SOAPRL_TAG (image tag, latest).
#   SOAP_TOKEN (required, no default: the shared actor token, e.g. `openssl rand -hex 16`; compose
#   stops with a message when it is unset, rather than fall back to a token anyone can read here).
#
# Hardening: read-only root filesystem (the binaries write only to the run volume, the /tmp
# tmpfs (iceoryx2's /tmp/iceoryx2) and /dev/shm), every capability dropped, no-new-privileges;
# the image's user is the non-root soaprl (10001).
# Compose file format 2.4: shm_size, healthcheck conditions and init work with docker-compose
# 1.29 (Debian's) and with the `docker compose` plugin alike.
version: "2.4"

services:
  learner:
    image: soaprl:${SOAPRL_TAG:-latest}
    command: ["learner"]
    init: true
    environment:
      SOAP_ENV: ${SOAP_ENV:-corridor-l20}
      SOAP_ALGO: ${SOAP_ALGO:-soap}
      SOAP_SEED: ${SOAP_SEED:-1}
      SOAP_MODE: ${SOAP_MODE:-async}
      SOAP_N_ENVS: ${SOAP_N_ENVS:-2}
      SOAP_TOTAL_STEPS: ${SOAP_TOTAL_STEPS:-}
      SOAP_TOKEN: ${SOAP_TOKEN:?set SOAP_TOKEN to a random secret, e.g. export SOAP_TOKEN=`openssl rand -hex 16`, or put it in deploy/.env}
      SOAP_LEARNER_ARGS: ${SOAP_LEARNER_ARGS:-}
      SOAP_LISTEN: 0.0.0.0:50051
      SOAP_RUN_DIR: /var/lib/soaprl/run
    # iceoryx2 keeps its segments in /dev/shm (64 MB by default in a container); the learner
    # serves shared memory to actors in its own IPC namespace (--local-actors).
    shm_size: 256m
    read_only: true
    tmpfs: [/tmp]
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    volumes:
      # A restarted learner finds its checkpoint here and resumes (the entrypoint adds --resume).
      - runs:/var/lib/soaprl
    networks: [soaprl]
    healthcheck:
      test: ["CMD", "/usr/local/bin/learner", "status", "--connect", "http://127.0.0.1:50051"]
      interval: 5s
      timeout: 3s
      retries: 3
      start_period: 10s
    # Exit 0 means the run is finished: not restarted. A crash is, and resumes.
    restart: on-failure
    stop_grace_period: 30s

  actor:
    image: soaprl:${SOAPRL_TAG:-latest}
    command: ["actor"]
    init: true
    environment:
      SOAP_LEARNER: learner:50051
      SOAP_ACTOR_ENVS: ${SOAP_ACTOR_ENVS:-1}
      SOAP_TRANSPORT: ${SOAP_TRANSPORT:-auto}
      SOAP_TOKEN: ${SOAP_TOKEN:?set SOAP_TOKEN (see the learner service)}
      SOAP_ACTOR_ARGS: ${SOAP_ACTOR_ARGS:-}
    shm_size: 64m
    read_only: true
    tmpfs: [/tmp]
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    networks: [soaprl]
    depends_on:
      learner:
        condition: service_healthy
    # Actors exit 0 when training is over; anything else (gave up waiting, crashed) restarts.
    restart: on-failure
    scale: 2

networks:
  soaprl:
    driver: bridge

volumes:
  runs:
