"""agc_rt: a controller runtime for pump-controlled hydraulic roll-gap (AGC) cylinders."""

__version__ = "0.2.0"
