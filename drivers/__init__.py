"""Real device side: python-can bus, CANopen and CiA 402 behind the Hardware protocol."""
