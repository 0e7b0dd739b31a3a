"""The reliability tests reuse the HIL fixtures (a private virtual CAN channel per test, the
simulated-CAN config in lockstep) rather than copying them."""

from tests.hil.conftest import can_cfg, channel  # noqa: F401 - fixtures, used by name
