#!/usr/bin/env bash
# Checks docker/ without a Docker engine. Called by scripts/test.
set -euo pipefail
cd "$(dirname "$0")"
hadolint Dockerfile
hadolint rerun.Dockerfile
check-jsonschema --builtin-schema vendor.compose-spec compose.yaml compose.gpu.yaml
for f in k8s/*.yaml k8s/gpu/*.yaml; do
    kubernetes-validate --strict --quiet "$f"
done
echo "docker/lint.sh: Dockerfile (cpu and gpu targets), rerun.Dockerfile, compose.yaml, compose.gpu.yaml, k8s/*.yaml and k8s/gpu/*.yaml pass"
