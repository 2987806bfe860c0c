"""Solving: settings, strategies, the iteration (plain and constrained), results and statuses."""
