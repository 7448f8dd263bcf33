"""Generated fruitmap.v1 protobuf and gRPC code: do not edit (scripts/gen_proto.sh)."""
