# The mapper is stateful (sessions, submaps, the completion queue): one replica per volume.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: fruitmap-mapper
spec:
  serviceName: fruitmap-mapper
  replicas: 1
  selector:
    matchLabels: {app: fruitmap-mapper}
  template:
    metadata:
      labels: {app: fruitmap-mapper}
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9102"}
    spec:
      terminationGracePeriodSeconds: 60
      containers:
        - name: mapper
          image: fruitmap:0.1.0
          args: ["serve", "mapper", "--host", "0.0.0.0", "--port", "50052",
                 "--completer", "dns:///fruitmap-completer:50051",
                 "--data-dir", "/var/lib/fruitmap",
                 "--metrics-port", "9102", "--log-format", "json"]
          ports: [{containerPort: 50052, name: grpc}, {containerPort: 9102, name: metrics}]
          readinessProbe:
            grpc: {port: 50052}
          volumeMounts:
            - {name: state, mountPath: /var/lib/fruitmap}
  volumeClaimTemplates:
    - metadata: {name: state}
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 10Gi}}
---
apiVersion: v1
kind: Service
metadata:
  name: fruitmap-mapper
spec:
  selector: {app: fruitmap-mapper}
  ports: [{port: 50052, name: grpc}]
