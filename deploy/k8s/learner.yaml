# The learner: one replica (a run has exactly one learner), its run dir on a persistent volume
# so a rescheduled pod resumes from the checkpoint (the image's entrypoint adds --resume).
# The image is soaprl:<git sha> from deploy/build-image.sh; load it into the cluster's nodes
# (e.g. `docker save soaprl:TAG | ctr -n k8s.io images import -`, `kind load docker-image`)
# or push it to your registry and change `image:`.
#
# The token comes from the Secret soap-token that you create (see kustomization.yaml), mounted
# as a file and read with --token-file: it is never in the repository, the pod spec or argv.
# The root filesystem is read-only; the learner writes only to its run dir (the volume),
# /tmp (iceoryx2's /tmp/iceoryx2) and /dev/shm (iceoryx2 segments), all mounted below.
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
      automountServiceAccountToken: false   # the learner never talks to the API server
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001                    # the image's user soaprl
        runAsGroup: 10001
        fsGroup: 10001                      # the volume and the token file readable by it
        seccompProfile: {type: RuntimeDefault}
      terminationGracePeriodSeconds: 30   # SIGTERM: the learner writes a final checkpoint
      containers:
        - name: learner
          image: soaprl:latest
          imagePullPolicy: IfNotPresent
          args: ["learner", "--token-file", "/etc/soaprl/token/token"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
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
          # The standard gRPC health service, on the same port and without the token.
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            initialDelaySeconds: 15
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {memory: 2Gi}
          volumeMounts:
            - {name: runs, mountPath: /var/lib/soaprl}
            - {name: tmp, mountPath: /tmp}
            - {name: dshm, mountPath: /dev/shm}     # iceoryx2, for actors in the same pod
            - {name: token, mountPath: /etc/soaprl/token, readOnly: true}
      volumes:
        - name: tmp
          emptyDir: {sizeLimit: 64Mi}
        - name: dshm
          emptyDir: {medium: Memory, sizeLimit: 256Mi}
        - name: token
          secret: {secretName: soap-token, defaultMode: 0440}
  volumeClaimTemplates:
    - metadata: {name: runs}
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 1Gi}}
