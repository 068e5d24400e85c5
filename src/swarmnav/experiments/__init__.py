"""Scenarios, runs and their results: the layer on top of sim, control and geometry."""
