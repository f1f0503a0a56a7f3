"""Benchmarks behind ``synform bench``: they measure, and write JSON; tests only smoke them."""
