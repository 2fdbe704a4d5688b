# kubectl apply -k deploy/k8s, after creating the token Secret (it is not in the repository):
#   kubectl create secret generic soap-token --from-literal=token="$(openssl rand -hex 16)"
# `make test` checks these manifests against the Kubernetes schemas (make k8s-validate); they
# have not been applied to a cluster here (this machine has no Kubernetes).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources: [learner.yaml, actor.yaml, networkpolicy.yaml]
