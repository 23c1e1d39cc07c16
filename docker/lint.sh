#!/usr/bin/env bash
# Checks docker/ without a Docker engine. Called by scripts/test.
set -euo pipefail
cd "$(dirname "$0")"
hadolint Dockerfile
hadolint rerun.Dockerfile
check-jsonschema --builtin-schema vendor.compose-spec compose.yaml
for f in k8s/*.yaml; do
    kubernetes-validate --strict --quiet "$f"
done
echo "docker/lint.sh: Dockerfile, rerun.Dockerfile, compose.yaml and k8s/*.yaml pass"
