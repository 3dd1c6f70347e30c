"""The simulation stage: controllers (control), options (config), the PyBullet world (world),
the tracking loops in Python and C (loops, _fastsim.c), results and sim.csv (report), the
stage itself (simulate) and test motions (motions)."""
