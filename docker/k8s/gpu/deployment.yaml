# The GPU variant of ../deployment.yaml: the same instances on GPU nodes,
# each with one NVIDIA GPU (the NVIDIA device plugin's `nvidia.com/gpu`),
# running the image's `gpu` target with the `gpu` backend. Apply it in
# place of ../deployment.yaml (same name and labels, so the service and
# ingress are shared):
#   kubectl apply -f docker/k8s/pvc.yaml -f docker/k8s/service.yaml -f docker/k8s/ingress.yaml -f docker/k8s/gpu/
apiVersion: apps/v1
kind: Deployment
metadata:
  name: twill
  labels:
    app.kubernetes.io/name: twill
spec:
  replicas: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: twill
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 1
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: twill
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "7878"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      # Draining (SIGTERM → finish the tick, save, close clients) takes well under this.
      terminationGracePeriodSeconds: 30
      # GPU nodes are usually tainted for GPU work only.
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: twill
          image: twill:gpu
          imagePullPolicy: IfNotPresent
          args: ["--no-demo"]
          ports:
            - name: http
              containerPort: 7878
          env:
            - name: TWILL_INSTANCE_ID
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            - name: TWILL_PUBLIC_URL
              value: "https://twill.example.com"
            - name: TWILL_ALLOWED_ORIGINS
              value: "https://twill.example.com"
            - name: TWILL_STATE_DIR
              value: /var/lib/twill
            - name: TWILL_BACKEND
              value: gpu
            - name: NVIDIA_DRIVER_CAPABILITIES
              value: compute,utility,graphics
          readinessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              memory: 2Gi
              nvidia.com/gpu: 1
          volumeMounts:
            - name: state
              mountPath: /var/lib/twill
      volumes:
        - name: state
          persistentVolumeClaim:
            claimName: twill-state
