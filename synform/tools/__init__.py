"""Tools around the system: benchmarks, deployment files, generated formations."""
