"""gRPC plumbing shared by both servers: array codecs, error mapping, server lifecycle."""
