"""What both benchmark scripts report about the machine and the software they measured."""

from __future__ import annotations

import os
import platform
from pathlib import Path

from ffsat_drake.util import package_version


def load() -> str:
    """The 1, 5 and 15 min load averages, or "unknown"."""
    try:
        return ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_lines(*, load_before: str, load_after: str, packages: list[str]) -> list[str]:
    """The report's machine, load and versions bullets (``packages``: after drake and numpy)."""
    versions = ", ".join(
        f"{name} {package_version(name)}" for name in ["drake", "numpy", *packages, "ffsat_drake"]
    )
    return [
        f"- machine: {platform.node()}, {_cpu_model()}, {os.cpu_count()} logical CPU(s), "
        f"{platform.system()} {platform.release()}",
        f"- load average (1, 5, 15 min) before: {load_before}; after: {load_after} (the "
        "machine is shared: other work raises it and slows every number here)",
        f"- versions: Python {platform.python_version()}, {versions}",
    ]
