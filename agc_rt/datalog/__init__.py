"""Cycle sinks: MCAP and in-memory."""
