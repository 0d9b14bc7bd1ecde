"""Output of the benchmark scripts: aligned text tables, or with ``--markdown`` a section of docs/benchmarks.md.

A script adds the option with :func:`add_option`, opens a :class:`Report`
with its title and prints through it::

    out = Report(args.markdown, "Detection")
    t = out.table(["shape", "total s"])
    t.row("square", f"{1.89:.2f}")
    out.note("warm-up 12 s, not in the rows")

With ``--markdown`` the section starts with a level-2 heading and the
command, date (UTC), commit and machine that produced it, and every table is
a markdown table; ``tools/benchmarks_md.py`` runs the scripts and writes their
sections into docs/benchmarks.md. Without it, tables are aligned text, as a
terminal shows them. Rows are printed as they come (``flush``), so a long run
shows its progress either way. A script that collects its rows first prints
``preamble()`` and then ``table(rows, header)``.
"""

import datetime
import os
import platform
import shlex
import subprocess
import sys

__all__ = ["add_option", "provenance", "preamble", "table", "Report", "Table"]


def add_option(parser):
    """Add ``--markdown`` to an argparse parser."""
    parser.add_argument("--markdown", action="store_true",
                        help="print the tables as a markdown section of docs/benchmarks.md (command, date, "
                             "commit and machine first)")


def _commit():
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        head = subprocess.run(["git", "-C", here, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              timeout=10).stdout.strip()
        # docs/benchmarks.md is what tools/benchmarks_md.py rewrites between its sections
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--untracked-files=no", "--",
                                ":/", ":(exclude,top)docs/benchmarks.md"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (no git)"
    return (head or "unknown") + (" with uncommitted changes" if dirty else "")


def _memory_gib():
    try:
        with open("/proc/meminfo") as fh:
            kib = int(next(line for line in fh if line.startswith("MemTotal")).split()[1])
        return kib / 2**20
    except (OSError, StopIteration, ValueError):
        return None


def provenance(argv=None):
    """``{"command", "date", "commit", "machine"}`` of this run (``argv``: ``sys.argv`` by default)."""
    argv = list(sys.argv if argv is None else argv)
    script = os.path.relpath(os.path.abspath(argv[0]), os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    command = " ".join(["python3", shlex.quote(script)] + [shlex.quote(a) for a in argv[1:]])
    mem = _memory_gib()
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    machine = (f"{platform.system()} {platform.machine()}, {os.cpu_count()} CPUs"
               + (f", {mem:.0f} GiB" if mem else "") + f", Python {platform.python_version()}"
               + (f", load average {load[0]:.1f} at the start" if load else ""))
    return {"command": command, "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "commit": _commit(), "machine": machine}


class Report:
    """Where a benchmark prints: its title, tables and notes, as text or markdown."""

    def __init__(self, markdown, title, *, argv=None, file=None):
        self.markdown, self.file = bool(markdown), file or sys.stdout
        if self.markdown:
            p = provenance(argv)
            self._print(f"## {title}\n\n`{p['command']}`\n\n{p['date']}, commit {p['commit']}; {p['machine']}.")
        else:
            self._print(title)

    def _print(self, text=""):
        print(text, file=self.file, flush=True)

    def note(self, text):
        """A line of text (a paragraph in markdown)."""
        self._print(("\n" + text) if self.markdown else text)

    def table(self, columns, *, caption=None, widths=None):
        """Start a table; its rows are printed by :meth:`Table.row` as they come."""
        if caption:
            self.note(f"{caption}:" if self.markdown else caption)
        return Table(self, list(columns), widths)


class Table:
    """One table of a :class:`Report`: the header is printed now, each row by :meth:`row`."""

    def __init__(self, report, columns, widths=None):
        self.report, self.columns = report, columns
        self.widths = list(widths) if widths else [max(len(c), 8) for c in columns]
        self.widths = [max(w, len(c)) for w, c in zip(self.widths, columns)]
        if report.markdown:
            report._print("\n| " + " | ".join(columns) + " |\n|" + "---|" * len(columns))
        else:
            head = self._text(columns)
            report._print(head + "\n" + "-" * len(head))

    def _text(self, cells):
        return "  ".join(f"{c:<{w}}" if k == 0 else f"{c:>{w}}" for k, (c, w) in enumerate(zip(cells, self.widths)))

    def row(self, *cells):
        """Print one row (cells formatted by the caller; as many as the columns)."""
        if len(cells) != len(self.columns):
            raise ValueError(f"a row of {len(cells)} cells in a table of {len(self.columns)} columns")
        cells = [str(c) for c in cells]
        if self.report.markdown:
            self.report._print("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        else:
            self.report._print(self._text(cells))


def preamble(argv=None):
    """The provenance lines of a markdown section (command, date, commit, machine), as one string."""
    p = provenance(argv)
    return f"`{p['command']}`\n\n{p['date']}, commit {p['commit']}; {p['machine']}.\n"


def _cell(x):
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.3g}" if abs(x) < 100 else f"{x:.0f}"
    return str(x).replace("|", "\\|")


def table(rows, header):
    """A whole markdown table of `rows` (sequences of cells; floats to 3 significant digits) under `header`."""
    lines = ["| " + " | ".join(map(str, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)
