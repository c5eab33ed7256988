"""Benchmarks (`make bench`): each prints its figures and ratios against a named baseline."""
