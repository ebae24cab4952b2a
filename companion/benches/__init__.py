"""Benchmarks that print tables and write their run folders (``companion bench ...``).

* :mod:`companion.benches.reliability` — ``companion bench reliability``: fuzz, floods, a lossy
  proxy flight and a soak against a ``plant-sitl`` process (issue 12).
"""
