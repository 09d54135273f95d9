# Isochron chart values. Every key under `server` is a server flag, written in camelCase after
# the flag's name (`--max-concurrent-rpcs` -> maxConcurrentRpcs) and passed to the container as
# its environment variable (ISOCHRON_MAX_CONCURRENT_RPCS); `python -m service.server --help`
# lists them with their defaults. A key left null (~) keeps the server's default.

image:
  repository: isochron
  # default: the chart's appVersion
  tag: ""
  pullPolicy: IfNotPresent
imagePullSecrets: []

nameOverride: ""
fullnameOverride: ""

# Ignored while the HPA is on (it owns the replica count).
replicaCount: 2

server:
  # the pod listens on every interface; the ports are also the container ports below
  host: "[::]"
  port: 50051
  metricsPort: 9090
  # solver worker processes: one per core of the CPU request (the server's default, one per
  # core it can see, would count the node's cores, not the pod's)
  workers: 1
  # most idle workers one joint-space Plan's methods are spread over (server default 0 =
  # every worker; 1 = one a Plan); with one worker a pod, nothing to spread
  planWorkers: ~
  # solver calls in flight (running or queued for a worker) before RESOURCE_EXHAUSTED
  # OVERLOADED with a retry hint (server default 32); health never counts
  maxConcurrentRpcs: 32
  # the server's own cap on one solver call, s (server default 60)
  maxRequest: ~
  # resident MiB a worker may reach before it is replaced (below the pod's memory limit, so
  # one huge request fails alone instead of the kubelet killing the pod)
  workerMemoryMb: 1536
  # TLS: PEM paths inside the container (mount a Secret with extraVolumes); with
  # tlsClientCa, mutual TLS. Empty: plaintext.
  tlsCert: ~
  tlsKey: ~
  tlsClientCa: ~
  # request caps (server defaults: 10000 waypoints, 64 joints, 2e6 samples per stream,
  # 100000 grid points, |q| <= 1e4 rad or m, 10000 points per chunk, 16 MiB requests,
  # 64 MiB Plan responses)
  maxWaypoints: ~
  maxJoints: ~
  maxSamples: ~
  maxGridPoints: ~
  maxAbsPosition: ~
  maxChunkSize: ~
  maxMessageBytes: ~
  maxResponseBytes: ~
  # DEBUG, INFO, WARNING or ERROR; the server logs one JSON line per call on stderr
  logLevel: INFO
  # On SIGTERM: health NOT_SERVING for drainDelay s while calls are still accepted (clients
  # that watch health leave first), then in-flight calls get `grace` s to finish.
  drainDelay: 2
  grace: 8

# Extra command-line arguments and environment variables, appended as they are.
extraArgs: []
extraEnv: []
# e.g. a Secret with TLS files, mounted read-only
extraVolumes: []
extraVolumeMounts: []

# Before SIGTERM the pod keeps serving for this long, while the endpoints controller, kube-proxy,
# DNS and L7 proxies take it out of rotation.
preStopSleepSeconds: 5
# terminationGracePeriodSeconds: default = preStopSleepSeconds + server.drainDelay +
# server.grace + terminationMarginSeconds (rounded up); a value given here must not be shorter
# than that sum (the chart refuses to render), or the kubelet would SIGKILL in-flight calls.
terminationGracePeriodSeconds: ~
terminationMarginSeconds: 5

# Sized from bench/results/service.json: one worker is one core of solver work; the front
# end and one worker hold about 420 MB resident (each further worker about 200 MB), and a
# request at the 10000-waypoint cap needs about 0.5 GB more in its worker while it runs.
resources:
  requests:
    cpu: "1"
    memory: 768Mi
  limits:
    cpu: "2"
    memory: 2Gi

autoscaling:
  enabled: true
  minReplicas: 2
  maxReplicas: 10
  # % of the CPU request (1 core = one worker's solver capacity)
  targetCPUUtilizationPercentage: 70
  # wait before removing replicas after a burst, s
  scaleDownStabilizationSeconds: 300

podDisruptionBudget:
  enabled: true
  # one of minAvailable / maxUnavailable
  maxUnavailable: 1
  minAvailable: ~

# gRPC probes on the standard health service (grpc.health.v1, service "").
probes:
  startup:
    periodSeconds: 2
    timeoutSeconds: 5
    # up to 60 s to import the solvers and bind
    failureThreshold: 30
  readiness:
    periodSeconds: 5
    timeoutSeconds: 5
    failureThreshold: 2
  liveness:
    periodSeconds: 10
    # generous: a replica busy with solves answers health more slowly
    timeoutSeconds: 5
    failureThreshold: 6

service:
  # the regular Service: one virtual IP, for an L7 gRPC proxy (ingress, mesh, gateway)
  type: ClusterIP
  port: 50051
  metricsPort: 9090
  annotations: {}
  # the headless Service (clusterIP: None): DNS returns every ready pod, for client-side
  # round_robin (dns:///<release>-isochron-headless.<namespace>.svc.cluster.local:50051)
  headless:
    enabled: true
    annotations: {}

# Prometheus scrape annotations on the pods (the metrics port serves /metrics).
metrics:
  scrapeAnnotations: true
  path: /metrics

podAnnotations: {}
podLabels: {}

podSecurityContext:
  runAsNonRoot: true
  runAsUser: 10001
  runAsGroup: 10001
  fsGroup: 10001
  seccompProfile:
    type: RuntimeDefault

securityContext:
  allowPrivilegeEscalation: false
  readOnlyRootFilesystem: true
  privileged: false
  capabilities:
    drop: [ALL]

# The server writes no files; /tmp (the image's working directory and MPLCONFIGDIR) is a
# small writable emptyDir for the libraries that create a cache directory on import.
tmpVolume:
  sizeLimit: 64Mi

nodeSelector: {}
tolerations: []
affinity: {}
# spread replicas over nodes (best effort)
topologySpread:
  enabled: true
  topologyKey: kubernetes.io/hostname
  maxSkew: 1
