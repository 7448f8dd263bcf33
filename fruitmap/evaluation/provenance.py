"""Where a benchmark's numbers come from: its command line, machine, date and git commit.

Every benchmark and drill writes these beside its results, so that a table in `docs/` can name
the command, the machine and the commit that made it.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path


def machine() -> str:
    """The processor and the CPUs this process may use, e.g. 'x86_64, 2 CPUs'."""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs"


def git_commit() -> str:
    """The commit the code runs from (with `-dirty` when files differ), or "" outside git."""
    try:
        return subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def provenance() -> dict[str, str]:
    """The `command`, `machine`, `date` (UTC) and `git_commit` of this run of `fruitmap`."""
    return {
        "command": "fruitmap " + " ".join(sys.argv[1:]),
        "machine": machine(),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
    }
