"""The simulated mill: plant physics, sensors, in-process hardware and CANopen node emulators."""
