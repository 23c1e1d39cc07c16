#!/usr/bin/env python3
"""Generates twill/v1/twill_pb2.py from proto/twill/v1/twill.proto with the
protoc bundled in grpcio-tools (no system protoc). Run again after editing
the .proto; the generated file is not committed."""
import pathlib
import sys

from grpc_tools import protoc

HERE = pathlib.Path(__file__).resolve().parent
PROTO_ROOT = HERE.parent.parent / "proto"


def main() -> int:
    out = HERE / "generated"
    out.mkdir(exist_ok=True)
    args = ["protoc", f"-I{PROTO_ROOT}", f"--python_out={out}", str(PROTO_ROOT / "twill" / "v1" / "twill.proto")]
    code = protoc.main(args)
    if code != 0:
        print("protoc failed", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
