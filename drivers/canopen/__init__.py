"""CANopen services used by the driver (one module per service)."""
