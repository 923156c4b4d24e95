"""Scenarios and the paper's experiments."""
