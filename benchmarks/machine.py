"""The line every benchmark prints first: the machine it measured on."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def machine() -> str:
    """nproc, CPU model, Python version and the load when measured."""
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{os.cpu_count()} cores ({model}), Python {platform.python_version()}, "
            f"load average {load:.1f} at the start")
