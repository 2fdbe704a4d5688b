# deploy: the container image (no registry), the docker-compose cluster and its fault test.
# See deploy/README.md. None of these run in `make test`.
COMPOSE_PROJECT ?= soaprl
COMPOSE := $(shell docker compose version >/dev/null 2>&1 && echo "docker compose" || echo docker-compose) \
  -p $(COMPOSE_PROJECT) -f $(ROOT)/deploy/docker-compose.yml
ACTORS ?= 2

.PHONY: image cluster-up cluster-down cluster-test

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
