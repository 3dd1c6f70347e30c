"""The rules of every simulation setting, in one place (no imports, so the problem schema can
read them cheaply): the problem file's ``simulation`` keys (``armplan validate``, ``plan``) take
their bounds from here, and :mod:`armplan.sim.config`'s dataclasses check ``armplan simulate``'s
flags (and any library caller) against the same numbers."""


DT_MIN, DT_MAX = 1e-5, 0.05
"""Simulation time step bounds, s."""

SETTLE_MAX = 60.0
"""Longest settling time simulated after the trajectory (simulation.duration_pad, --settle), s."""

DELAY_MAX_STEPS = 1000
"""Longest measurement delay, steps (simulation.mismatch.delay_steps, --delay)."""

PAYLOAD_MAX = 100.0
"""Heaviest unknown payload, kg (simulation.mismatch.payload_kg, --payload)."""

FRICTION_SCALE_MAX = 101.0
"""Largest plant/model friction ratio (1 + simulation.mismatch.extra_friction, at most 100)."""

MAX_STEPS = 200_000
"""Most simulation steps of one run (200 s at 1 ms; each step keeps about 0.5 kB of log per
controller)."""
