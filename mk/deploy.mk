# deploy: the container image (no registry), the docker-compose cluster and its fault tests.
# See deploy/README.md. Only fault-schedule-short runs in `make test` (when Docker is reachable).
COMPOSE_PROJECT ?= soaprl
COMPOSE := $(shell docker compose version >/dev/null 2>&1 && echo "docker compose" || echo docker-compose) \
  -p $(COMPOSE_PROJECT) -f $(ROOT)/deploy/docker-compose.yml
ACTORS ?= 2

.PHONY: image cluster-up cluster-down cluster-test fault-schedule fault-schedule-short

## image: soaprl:<git short sha> and soaprl:latest by `docker import` of a rootfs tarball of
## target/release/{learner,actor} and their ldd libraries (built first if missing).
image:
	$(ROOT)/deploy/build-image.sh

## cluster-up: learner + $(ACTORS) actors on a private network (settings: SOAP_* variables, see
## deploy/docker-compose.yml; SOAP_N_ENVS should be ACTORS x SOAP_ACTOR_ENVS). Status:
## $(COMPOSE) exec learner learner status --connect http://127.0.0.1:50051
cluster-up: image
	$(COMPOSE) up -d --scale actor=$(ACTORS)
	$(COMPOSE) ps

## cluster-down: stop and remove the cluster's containers and network; the run volume stays
## (a later cluster-up resumes the run) unless CLUSTER_DOWN_FLAGS=-v.
CLUSTER_DOWN_FLAGS ?=
cluster-down:
	$(COMPOSE) down --remove-orphans $(CLUSTER_DOWN_FLAGS)

## cluster-test: image + compose cluster (project soaprl-ctest) + faults across containers:
## actor cut off the network and back, learner killed and resumed, run finished (~2 min).
cluster-test:
	$(ROOT)/deploy/cluster-test.sh

## fault-schedule: a seeded random fault schedule against the cluster (deploy/fault-schedule.py,
## project soaprl-faults, as root): a fault-free reference cluster run, then 12 faults (kill -9 of
## actors and of the learner, partitions, a full disk on the learner's tmpfs, a frozen actor)
## with the invariants checked after each and at the end (~10 min; hard deadline FAULT_SECONDS).
## Settings: FAULT_SEED (1), FAULT_SECONDS, FAULT_STEPS, FAULT_COUNT, FAULT_KINDS, SOAPRL_KEEP=1.
FAULT_SEED ?= 1
fault-schedule:
	python3 $(ROOT)/deploy/fault-schedule.py --preset long --seed $(FAULT_SEED)

## fault-schedule-short: the same with 3 faults, a shorter run and an in-process reference (~2-3 min,
## deadline 600 s); `make test` runs it when `docker info` succeeds.
fault-schedule-short:
	python3 $(ROOT)/deploy/fault-schedule.py --preset short --seed $(FAULT_SEED)
