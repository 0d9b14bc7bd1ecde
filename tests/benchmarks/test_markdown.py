"""``--markdown`` of the benchmark scripts: a real run at a small size gives the section docs/benchmarks.md holds."""

import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
sys.path.insert(0, os.path.join(ROOT, "tools"))

import _markdown  # noqa: E402
import benchmarks_md  # noqa: E402


def _tables(text):
    """Every markdown table of ``text``: a list of rows, each a list of cells."""
    tables, current = [], None
    for line in text.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            if current is None:
                current = []
                tables.append(current)
            current.append(cells)
        else:
            current = None
    return tables


def test_nearregular_markdown_section_at_a_small_size():
    argv = ["benchmarks/nearregular.py", "--families", "nearregular_family", "--seeds", "10", "--vertices",
            "5000", "--markdown"]
    out = subprocess.run([sys.executable] + argv, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("## Near-regular lattices (5,000 vertices")
    assert lines[2] == "`python3 " + " ".join(argv) + "`"                       # the command, as run
    assert re.match(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC, commit [0-9a-f]{7,}", lines[4])   # date, commit
    assert f"{os.cpu_count()} CPUs" in lines[4]                                   # the machine
    [table] = _tables(out.stdout)
    header, rule, *rows = table
    assert header[:2] == ["family", "seed"] and len(header) == 11
    assert rule == ["---"] * len(header)
    assert [r[:2] for r in rows] == [["nearregular_family", "10"]]
    assert all(len(r) == len(header) for r in rows)
    for r in rows:                                     # measured cells, not placeholders
        assert 0.0 <= float(r[4]) <= 1.0 and 0.0 <= float(r[5]) <= 1.0 and float(r[10]) > 0


def test_text_and_markdown_tables_of_the_helper(capsys):
    argv = [os.path.join(ROOT, "benchmarks", "x.py"), "--markdown"]
    out = _markdown.Report(True, "T", argv=argv)
    t = out.table(["a", "b"])
    t.row("x|y", 1)
    with pytest.raises(ValueError, match="2 columns"):
        t.row(1)
    md = capsys.readouterr().out
    assert md.startswith("## T\n\n`python3 benchmarks/x.py --markdown`\n")
    assert _tables(md) == [[["a", "b"], ["---", "---"], ["x\\|y", "1"]]]
    _markdown.Report(False, "T", argv=argv).table(["a", "b"]).row("x", 1)
    text = capsys.readouterr().out.splitlines()
    assert text[0] == "T" and text[1].split() == ["a", "b"] and set(text[2]) == {"-"} and text[3].split() == ["x", "1"]


def test_doc_sections_round_trip(tmp_path):
    bodies = {"detect": "## D\n\n| a |\n|---|\n| 1 |\n", "scans": "## S\n"}
    text = benchmarks_md.document(bodies)
    assert benchmarks_md.read_sections(text) == bodies
    assert text.startswith(benchmarks_md.INTRO) and text.index("## D") < text.index("## S")


def test_the_doc_is_the_tools_output():
    """docs/benchmarks.md holds the tool's introduction and only sections it names, each with its command."""
    text = open(os.path.join(ROOT, "docs", "benchmarks.md")).read()
    bodies = benchmarks_md.read_sections(text)
    assert bodies and set(bodies) <= {n for n, _ in benchmarks_md.SECTIONS}
    assert text == benchmarks_md.document(bodies)
    commands = dict(benchmarks_md.SECTIONS)
    for name, body in bodies.items():
        script = commands[name].split()[0]
        assert body.splitlines()[2].startswith(f"`python3 {script}"), name


def test_accuracy_recorder_wraps_the_rules_it_records():
    # benchmarks/accuracy.py replaces pipeline functions by recording wrappers: a change of their
    # signatures must show here, not first in a benchmark run
    import accuracy

    recorder = accuracy._Recorder()
    try:
        row = accuracy.run_draw("square", 0, 6000, 100, recorder)
    finally:
        recorder.restore()
    assert row["positive"] and row["score"]["lattices"][0]["recall"] > 0.9
    assert row["confidence"] and row["share"] and all(0.0 <= s <= 1.0 for s in row["share"])
