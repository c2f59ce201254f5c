"""tiltrack's LeafSystems, each a thin adapter over pure functions in the same module."""
