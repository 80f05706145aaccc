"""Benchmarks that run through the package's own pipeline: `deco bench learning`."""
