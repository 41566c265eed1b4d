"""Benchmarks behind `daqd bench ... --json`: each module has ``run(...) -> dict``."""
