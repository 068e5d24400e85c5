"""Runs on top of the world: results, sweeps and their store, the report, benchmarks."""
