"""Benchmarks that print tables and write their run folders (``companion bench ...``, ``make bench``).

Numbers are printed, never asserted in tests.

* :mod:`companion.benches.bench` — the dispatcher behind ``companion bench``.
* :mod:`companion.benches.reliability` — ``companion bench reliability``: fuzz, floods, a lossy
  proxy flight and a soak against a ``plant-sitl`` process (issue 12).
* :mod:`companion.benches.flood` — the flood measurement used by the ingress tests.
"""
