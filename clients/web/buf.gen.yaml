# Generates TypeScript for proto/twill/v1/twill.proto with protoc-gen-es
# (from node_modules) through buf (npm @bufbuild/buf): no system protoc.
version: v2
plugins:
  - local: protoc-gen-es
    out: src/gen
    opt: target=ts
