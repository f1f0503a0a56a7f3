"""Per-process credentials and the router's default-deny access control, generated from a
scenario (``docs/deployment.md``).
"""
