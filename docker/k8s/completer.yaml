# Completer workers: stateless, scaled freely. The headless Service gives clients (the mapper)
# one DNS A record per ready pod; they balance with gRPC round_robin over dns:///.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: fruitmap-completer
spec:
  # One core and one slot per pod, more pods: the measured best on a shared node
  # (docs/operations.md, "Threads, slots and workers per host").
  replicas: 6
  selector:
    matchLabels: {app: fruitmap-completer}
  template:
    metadata:
      labels: {app: fruitmap-completer}
      # Prometheus' conventional pod annotations (docs/operations.md, "Metrics and logs").
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9101"}
    spec:
      terminationGracePeriodSeconds: 30
      containers:
        - name: completer
          image: fruitmap:0.1.0
          args: ["serve", "completer", "--host", "0.0.0.0", "--port", "50051",
                 "--metrics-port", "9101", "--log-format", "json"]
          env:
            - {name: FRUITMAP_COMPLETER_MAX_CONCURRENT_REQUESTS, value: "1"}
            - {name: FRUITMAP_COMPLETER_TORCH_THREADS, value: "1"}
            - {name: FRUITMAP_COMPLETER_GRACE_S, value: "20"}
          ports: [{containerPort: 50051, name: grpc}, {containerPort: 9101, name: metrics}]
          resources:
            # idle 310 MiB + at most 1 GiB for the one request (docs/operations.md, "Work budget")
            requests: {cpu: "1", memory: 1536Mi}
            limits: {cpu: "1", memory: 2Gi}
          # Kubernetes' built-in gRPC probe speaks grpc.health.v1: ready only once priors are loaded.
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            initialDelaySeconds: 30
            periodSeconds: 20
---
apiVersion: v1
kind: Service
metadata:
  name: fruitmap-completer
spec:
  clusterIP: None
  selector: {app: fruitmap-completer}
  ports: [{port: 50051, name: grpc}]
