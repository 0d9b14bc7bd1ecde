"""Benchmark tables as markdown, headed by how they were made (command, date, commit, machine).

    from _markdown import preamble, table
    print(preamble())
    print(table(rows, ["shape", "wall (s)"]))
"""

import os
import platform
import shlex
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _cell(x):
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.3g}" if abs(x) < 100 else f"{x:.0f}"
    return str(x).replace("|", "\\|")


def table(rows, header):
    """A markdown table: ``header`` (column names) and ``rows`` (sequences of cells; floats to 3 digits)."""
    lines = ["| " + " | ".join(map(str, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _commit():
    try:
        out = subprocess.run(["git", "-C", HERE, "describe", "--always", "--dirty"], capture_output=True,
                             text=True, timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _cpu():
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def preamble(argv=None):
    """Lines naming the command, the date (UTC), the commit and the machine (cores, load, CPU)."""
    argv = sys.argv if argv is None else argv
    command = " ".join(shlex.quote(a) for a in [os.path.relpath(argv[0], HERE), *argv[1:]])
    machine = f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, {_cpu()}"
    return "\n".join([f"- command: `python3 {command}`", f"- date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
                      f"- commit: {_commit()}", f"- machine: {machine}, Python {platform.python_version()}", ""])
