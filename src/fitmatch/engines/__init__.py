"""How optimisation problems are solved, knowing nothing of vision: LP backends,
the sparse assignment engine, graph cuts."""
