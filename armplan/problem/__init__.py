"""The problem file: its schema, validation and the typed, SI-unit Problem."""
