# Saved sessions, shared by every instance (ReadWriteMany: NFS, CephFS,
# EFS and the like), so any instance can restore any session.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: twill-state
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 20Gi
