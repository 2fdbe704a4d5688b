# The learner: one replica (a run has exactly one learner), its run dir on a persistent volume
# so a rescheduled pod resumes from the checkpoint (the image's entrypoint adds --resume).
# The image is soaprl:<git sha> from deploy/build-image.sh; load it into the cluster's nodes
# (e.g. `docker save soaprl:TAG | ctr -n k8s.io images import -`, `kind load docker-image`)
# or push it to your registry and change `image:`.
apiVersion: v1
kind: Service
metadata:
  name: soaprl-learner
  labels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: learner}
spec:
  selector: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: learner}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: soaprl-learner
  labels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: learner}
spec:
  serviceName: soaprl-learner
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: learner}
  template:
    metadata:
      labels: {app.kubernetes.io/name: soaprl, app.kubernetes.io/component: learner}
    spec:
      # Exit 0 means the run is finished; a StatefulSet restarts it anyway, and the entrypoint
      # then resumes the finished run, which exits at once. Use a Job for one-shot runs.
      securityContext: {runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001, runAsNonRoot: true}
      terminationGracePeriodSeconds: 30   # SIGTERM: the learner writes a final checkpoint
      containers:
        - name: learner
          image: soaprl:latest
          imagePullPolicy: IfNotPresent
          args: ["learner"]
          ports:
            - {name: grpc, containerPort: 50051}
          env:
            - {name: SOAP_ENV, value: corridor-l20}
            - {name: SOAP_ALGO, value: soap}
            - {name: SOAP_SEED, value: "1"}
            - {name: SOAP_MODE, value: async}
            - {name: SOAP_N_ENVS, value: "8"}        # = actor replicas x SOAP_ACTOR_ENVS
            - {name: SOAP_TOTAL_STEPS, value: ""}    # empty: the env's paper budget
            - {name: SOAP_RUN_DIR, value: /var/lib/soaprl/run}
            - {name: SOAP_LEARNER_ARGS, value: "--actor-timeout 10"}
            - name: SOAP_TOKEN
              valueFrom: {secretKeyRef: {name: soaprl-token, key: token}}
          # The standard gRPC health service is served on the same port.
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            exec: {command: ["/usr/local/bin/learner", "status", "--connect", "http://127.0.0.1:50051"]}
            initialDelaySeconds: 15
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {memory: 2Gi}
          volumeMounts:
            - {name: runs, mountPath: /var/lib/soaprl}
            - {name: dshm, mountPath: /dev/shm}     # iceoryx2, for actors in the same pod
      volumes:
        - name: dshm
          emptyDir: {medium: Memory, sizeLimit: 256Mi}
  volumeClaimTemplates:
    - metadata: {name: runs}
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 1Gi}}
