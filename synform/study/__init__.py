"""``synform study compare``: experiment grids over scenarios, variants and seeds, with
statistics (docs/studies.md)."""
