"""Generated protobuf and gRPC code for the fruitmap.v1 API (do not edit; see scripts/gen_proto.sh)."""
