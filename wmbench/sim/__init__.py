"""Batched world: plant, odometry, sensing, reference path, controllers, episodes.

Numerical core: imports numpy only (no typer, rich, duckdb, matplotlib).
"""
