"""What the benches read about another process from Linux ``/proc``: CPU time and resident memory."""

from __future__ import annotations

import os
from pathlib import Path


def vm_rss_kb(pid: int) -> int | None:
    """Resident set size of a process in kB (Linux), None if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def cpu_time_s(pid: int) -> float | None:
    """User + system CPU seconds a process has used (``/proc/PID/stat`` fields 14 and 15)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


__all__ = ["cpu_time_s", "vm_rss_kb"]
