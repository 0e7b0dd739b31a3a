"""Control laws. Pure functions of (state, measurement, reference, dt): no clock, no I/O.

Imports allowed here: ``agc_rt.types``, ``agc_rt.model``, ``agc_rt.errors`` and this package.
"""
