"""Benchmarks behind ``perimeter-mav bench ...`` (figures are medians; never asserted in tests)."""
