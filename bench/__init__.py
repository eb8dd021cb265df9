"""Benchmarks: timings as ratios against baselines taken in the same run (`python -m bench`)."""
