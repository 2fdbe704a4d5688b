# kubectl apply -k deploy/k8s   (not tested here: this machine has no Kubernetes)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources: [secret.yaml, learner.yaml, actor.yaml]
