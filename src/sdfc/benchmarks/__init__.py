"""Benchmarks: each module has ``main(argv) -> int`` and prints cost figures (``sdfc bench <name>``).

Figures are printed, never asserted in tests."""
