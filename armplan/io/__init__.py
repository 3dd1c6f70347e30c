"""Input and output: YAML with line numbers, CSV tables, atomic exports, plots."""
