# Actors: any number of replicas (kubectl scale deployment/soaprl-actor --replicas=N; keep the
# learner's SOAP_N_ENVS = replicas x SOAP_ACTOR_ENVS). Each pod is its own IPC namespace, so the
# transport is gRPC to the learner's Service. Actors reconnect with backoff when the learner
# restarts; they exit 0 when training is over (restartPolicy Always then starts them again,
# to wait for the next run: scale to 0 when done).
#
# The token is the Secret soap-token (see kustomization.yaml) as a file read with --token-file.
# Read-only root filesystem: the actor writes nothing but scratch files in /tmp and /dev/shm.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: soaprl-actor
  labels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: actor}
spec:
  replicas: 8
  selector:
    matchLabels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: actor}
  template:
    metadata:
      labels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: actor}
    spec:
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: actor
          image: soaprl:latest
          imagePullPolicy: IfNotPresent
          args: ["actor", "--token-file", "/etc/soaprl/token/token"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          env:
            - {name: SOAP_LEARNER, value: "soaprl-learner:50051"}
            - {name: SOAP_ACTOR_ENVS, value: "1"}
            - {name: SOAP_TRANSPORT, value: grpc}
            - {name: SOAP_ACTOR_ARGS, value: "--give-up-after 600"}
          resources:
            requests: {cpu: 500m, memory: 128Mi}
            limits: {memory: 512Mi}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
            - {name: dshm, mountPath: /dev/shm}
            - {name: token, mountPath: /etc/soaprl/token, readOnly: true}
      volumes:
        - name: tmp
          emptyDir: {sizeLimit: 64Mi}
        - name: dshm
          emptyDir: {medium: Memory, sizeLimit: 64Mi}
        - name: token
          secret: {secretName: soap-token, defaultMode: 0440}
