"""Benchmarks, run on demand (`make bench`), results written to bench/results/."""
