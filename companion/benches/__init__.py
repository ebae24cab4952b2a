"""Performance benches (``companion bench``, ``make bench``): printed tables, never asserted in tests."""
