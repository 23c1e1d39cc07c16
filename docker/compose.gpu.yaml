# The GPU variant of the local stack: twill built from the image's `gpu`
# target, with one NVIDIA GPU (needs the NVIDIA container toolkit).
#   docker compose -f docker/compose.yaml -f docker/compose.gpu.yaml up --build
# The server logs "solver backend: gpu on <adapter>" at start, and
# /metrics carries twill_backend_info{backend="gpu",adapter="…"}.
services:
  twill:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      target: gpu
    image: twill:gpu
    environment:
      TWILL_BACKEND: gpu
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu, graphics, compute, utility]
