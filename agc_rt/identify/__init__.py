"""Commissioning: identify the cylinder's model from experiments on the mill (docs/commissioning.md)."""
