# The gateway (ingress-nginx): a session's clients all reach the instance
# that owns it. Upstreams are chosen by consistent hashing (ketama) of the
# request path without its query, so /v1/sessions/{session}/ws of one
# session always lands on one instance, and only the sessions of an
# instance that leaves move. Long-lived WebSockets need the long timeouts.
apiVersion: networking.k8s.io/v1
kind: Ingress
metadata:
  name: twill
  annotations:
    nginx.ingress.kubernetes.io/upstream-hash-by: "$uri"
    nginx.ingress.kubernetes.io/proxy-read-timeout: "3600"
    nginx.ingress.kubernetes.io/proxy-send-timeout: "3600"
    nginx.ingress.kubernetes.io/proxy-body-size: "2m"
spec:
  ingressClassName: nginx
  rules:
    - host: twill.example.com
      http:
        paths:
          - path: /
            pathType: Prefix
            backend:
              service:
                name: twill
                port:
                  name: http
