# twill instances. Each runs the sessions whose clients the gateway sends
# to it (ingress.yaml hashes the session id in the URL); every instance
# saves its sessions to the shared volume, so when one dies the gateway
# rehashes its sessions to the others, which restore them from their last
# snapshot and journal on the first connection. See docs/scaling.md.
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
      containers:
        - name: twill
          image: twill:latest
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
          volumeMounts:
            - name: state
              mountPath: /var/lib/twill
      volumes:
        - name: state
          persistentVolumeClaim:
            claimName: twill-state
