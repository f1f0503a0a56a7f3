"""A stand-in agent and monitor written from docs/protocol.md and the shipped schemas only:
zenoh and msgpack, no synform import."""
