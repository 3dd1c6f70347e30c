"""The simulation stage: controllers (control) and tracking in PyBullet (simulate, the C loop)."""
