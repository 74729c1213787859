"""Reports render stored benchmark results into tables and plots; they never recompute results."""
