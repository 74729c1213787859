"""Benchmarks: ``benchmarks/perf/`` holds the throughput and latency scripts that measure the
speed and memory targets (they print figures and ratios against a reference path in the same run).
The model-benchmark matrix (models × datasets × metrics × seeds) is built on top of these packages."""
