"""The scenario format (TOML): schema, validation, ``--set`` overrides, loading, chaos plans and
the run-time fault command language. Every rule lives here, so every shell and every
process that fetches a scenario from the router accepts exactly the same files. Errors name
the field in one line (``docs/scenario.md``).
"""
