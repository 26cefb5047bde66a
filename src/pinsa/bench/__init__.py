"""Benchmarks of strategies over many seeded doughs: the paper's Table 1 and its figures."""
