# Python tools for `make test` besides gymnasium, pinned, in the same venv (.build/venv):
#   - kubernetes-validate: checks deploy/k8s/*.yaml against the Kubernetes OpenAPI schemas. The
#     wheel bundles the schemas of every Kubernetes release it knows, so validation needs no
#     network after the pip install.
#   - grpcio, grpcio-reflection, grpcio-health-checking, protobuf: the hostile probe
#     (tests/probe/hostile_probe.py) and deploy/grpc-probe.py, clients that learn the learner's
#     API from server reflection alone.
#   - tensorboard: its own event-file reader (EventAccumulator) checks the learner's
#     events.out.tfevents.* files (tests/gym/read_tfevents.py).
#
# Included after mk/gym.mk (it reuses GYM_ROOT, GYM_PY and GYM_STAMP).

KUBERNETES_VALIDATE_VERSION ?= 1.37.0
# The Kubernetes release whose schemas the manifests are checked against.
K8S_SCHEMA_VERSION ?= 1.37.0
GRPCIO_VERSION ?= 1.85.1
PROTOBUF_VERSION ?= 7.36.2
TENSORBOARD_VERSION ?= 2.21.0

PYTOOLS_STAMP := $(GYM_VENV)/.pytools-kv$(KUBERNETES_VALIDATE_VERSION)-grpc$(GRPCIO_VERSION)-pb$(PROTOBUF_VERSION)-tb$(TENSORBOARD_VERSION)
K8S_MANIFESTS := $(filter-out %/kustomization.yaml,$(wildcard $(GYM_ROOT)/deploy/k8s/*.yaml))

.PHONY: py-tools k8s-validate

## py-tools: kubernetes-validate, the gRPC reflection client libraries and tensorboard into .build/venv.
py-tools: $(PYTOOLS_STAMP)

$(PYTOOLS_STAMP): $(GYM_STAMP)
	$(GYM_PY) -m pip install --quiet --disable-pip-version-check \
		kubernetes-validate==$(KUBERNETES_VALIDATE_VERSION) \
		grpcio==$(GRPCIO_VERSION) grpcio-reflection==$(GRPCIO_VERSION) \
		grpcio-health-checking==$(GRPCIO_VERSION) protobuf==$(PROTOBUF_VERSION) \
		tensorboard==$(TENSORBOARD_VERSION)
	touch $@

## k8s-validate: every deploy/k8s manifest against the Kubernetes $(K8S_SCHEMA_VERSION) schemas
## (strict: unknown fields are errors), then deploy/policy-check.py: the security context of
## every pod, a NetworkPolicy for each, no committed Secret, kustomization.yaml complete, and
## the compose file's required SOAP_TOKEN and read-only, capability-free services.
k8s-validate: $(PYTOOLS_STAMP)
	$(GYM_PY) -m kubernetes_validate --strict --quiet -k $(K8S_SCHEMA_VERSION) $(K8S_MANIFESTS)
	$(GYM_PY) $(GYM_ROOT)/deploy/policy-check.py $(GYM_ROOT)/deploy
