apiVersion: v2
name: isochron
description: >-
  Isochron gRPC trajectory service: stateless replicas with gRPC health probes, a Service for
  an L7 proxy and a headless one for client-side round_robin, an HPA on CPU and a
  PodDisruptionBudget.
type: application
version: 0.1.0
appVersion: "0.1.0"
kubeVersion: ">=1.27.0-0"
keywords: [grpc, robotics, trajectory]
