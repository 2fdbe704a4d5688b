# Who may talk to whom (enforced only by a CNI plugin with NetworkPolicy support, e.g. Calico or
# Cilium; others ignore these objects). The learner's gRPC port is reachable from actor pods
# only, and the learner opens no connections itself; actors may reach the learner's port and
# the cluster DNS, nothing else, and accept no connections. `kubectl exec` into the learner pod
# (`learner status --connect http://127.0.0.1:50051`) is loopback and unaffected. Kubelet probes
# come from the node; CNIs let them through, but check yours if the gRPC probes fail.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: soaprl-learner
  labels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: learner}
spec:
  podSelector:
    matchLabels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: learner}
  policyTypes: [Ingress, Egress]
  ingress:
    - from:
        - podSelector:
            matchLabels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: actor}
      ports:
        - {protocol: TCP, port: 50051}
  egress: []
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: soaprl-actor
  labels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: actor}
spec:
  podSelector:
    matchLabels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: actor}
  policyTypes: [Ingress, Egress]
  ingress: []
  egress:
    - to:
        - podSelector:
            matchLabels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: learner}
      ports:
        - {protocol: TCP, port: 50051}
    - to:
        - namespaceSelector:
            matchLabels: {kubernetes.io/metadata.name: kube-system}
          podSelector:
            matchLabels: {k8s-app: kube-dns}
      ports:
        - {protocol: UDP, port: 53}
        - {protocol: TCP, port: 53}
