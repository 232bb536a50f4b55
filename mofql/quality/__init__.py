"""Measuring policies: held-out starts, methods side by side, metrics with intervals."""
