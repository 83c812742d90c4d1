"""Benchmarks behind ``sca-gym bench``: medians and ratios, run side by side."""
