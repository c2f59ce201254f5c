"""Scenario schema, builders that compose `systems`, experiments, metrics and the CLI."""
