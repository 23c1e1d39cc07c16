apiVersion: v1
kind: Service
metadata:
  name: twill
  labels:
    app.kubernetes.io/name: twill
spec:
  selector:
    app.kubernetes.io/name: twill
  ports:
    - name: http
      port: 80
      targetPort: http
