"""Write docs/benchmarks.md from the benchmark scripts' ``--markdown`` output.

    python3 tools/benchmarks_md.py                    # every section below
    python3 tools/benchmarks_md.py --only detect,flatten
    python3 tools/benchmarks_md.py --list             # the sections and their commands

Each section is one command of :data:`SECTIONS`, run from the repository
root with this interpreter; its standard output goes into the document
between ``<!-- benchmark NAME -->`` and ``<!-- end NAME -->``, so
``--only`` regenerates some sections and keeps the others as they are. The
commands hold the sizes the document was last written at; a section's own
first lines give its command, date, commit and machine. The document is
this tool's output: edit :data:`INTRO` or a command, not the file.
"""

import argparse
import os
import re
import shlex
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = os.path.join(ROOT, "docs", "benchmarks.md")

#: (name, command after ``python3``), in document order. Sizes are kept small
#: where the full run costs more CPU than a shared 2-core machine has to spare;
#: the full-size commands are the scripts' defaults (drop the size options).
SHEET_KINDS = ("partial_family,holes_family,multi_family,nearregular_family,tapered_wall_family,"
               "random_bumps,plain_noise,bond_family")
CLOSED_KINDS = "tube_family,capped_family,tyre_family,cup_family"
CLOSED_PLAIN_KINDS = "tube_family/plain,tyre_family/plain,cup_family/plain"
CLOSED_TEXTURED_KINDS = ("tube_family/random,tube_family/bond,capped_family/random,tyre_family/random,"
                         "tyre_family/bond,torus_family/random")

HELDOUT_SEEDS = ",".join(str(s) for s in range(1000, 1020))

SECTIONS = [
    ("accuracy_sheets", f"benchmarks/accuracy.py --split heldout --draws 20 --kinds {SHEET_KINDS} "
                        "--n-vertices 20000 --n-landmarks 300 --markdown"),
    ("accuracy_closed_plain", f"benchmarks/accuracy.py --split heldout --draws 20 --kinds {CLOSED_PLAIN_KINDS} "
                              "--n-vertices 20000 --n-landmarks 300 --markdown"),
    ("accuracy_closed_textured", f"benchmarks/accuracy.py --split heldout --draws 20 --kinds {CLOSED_TEXTURED_KINDS} "
                                 "--n-vertices 20000 --n-landmarks 300 --markdown"),
    ("accuracy_closed", f"benchmarks/accuracy.py --split heldout --draws 20 --kinds {CLOSED_KINDS} "
                        "--n-vertices 30000 --n-landmarks 300 --markdown"),
    ("accuracy_flared", "benchmarks/accuracy.py --split heldout --draws 20 --kinds flared_wall_family "
                        "--n-vertices 30000 --n-landmarks 300 --markdown"),
    ("accuracy_slab", "benchmarks/accuracy.py --split heldout --draws 20 --kinds "
                      "slab_family,slab_family/plain,slab_family/random --n-vertices 20000 --n-landmarks 300 "
                      "--markdown"),
    ("friezes", "benchmarks/friezes.py --seeds 0,1,2,3,4 --n-vertices 30000 --markdown"),
    ("friezes_heldout", f"benchmarks/friezes.py --seeds {HELDOUT_SEEDS} --n-vertices 30000 --markdown"),
    # drawn after the rules for rows side by side were settled on the seeds above (CHANGELOG)
    ("staggered_fresh", "benchmarks/friezes.py --families staggered_family --seeds "
                        + ",".join(str(s) for s in range(3000, 3020)) + " --n-vertices 30000 --markdown"),
    ("rotational", "benchmarks/rotational.py --seeds 60-79 --n-vertices 20000 --markdown"),
    ("parts", "benchmarks/parts.py --seeds 20-39 --n-vertices 20000 --rows --markdown"),
    ("detect", "benchmarks/detect.py --markdown"),
    ("flatten", "benchmarks/flatten.py --quick --child-sizes '' --markdown"),
    ("scaling", "benchmarks/scaling.py --sections stages --sizes 50000,250000 --markdown"),
    ("nearregular", "benchmarks/nearregular.py --seeds 10,11,12,13,14 --vertices 50000 --markdown"),
    ("applications", "benchmarks/applications.py --quick --markdown"),
    ("batch", "benchmarks/batch.py --files 4 --vertices 20000 --repeats 1 --markdown"),
    ("scans", "benchmarks/scans.py --modes default --markdown"),
    ("scans_points", "benchmarks/scans.py --modes points --markdown"),
    ("closed", "benchmarks/closed.py --markdown"),
    ("resolution", "benchmarks/resolution.py --shapes wall,perforated --sizes 50000,1000000 --markdown"),
    ("cli", "benchmarks/cli.py --sizes 50000,250000 --batch-files 0 --markdown"),
]

INTRO = """\
# Benchmarks

Every table below is the output of the command printed under its heading
(`python3 benchmarks/NAME.py ... --markdown`), with the date, commit and
machine of the run; the document is written by `python3 tools/benchmarks_md.py`
(`--only NAME` reruns one section), not by hand. Times are wall-clock on the
machine named, numba kernels warm (compilation or cache loading is printed
separately); on a shared machine the load average is given, and timings taken
under load are noisy. Several sections run at sizes smaller than the scripts'
defaults, to fit the CPU available when they were written: each section's
command says which. The same command without the size options gives the
full-size table.

The accuracy sections come first: draws never used for any calibration or
test (seeds 1000 and up, `benchmarks/accuracy.py --split heldout`), each rule's
margin to its threshold, and every draw; [heldout.md](heldout.md) reads them.
`benchmarks/versus.py OTHER_CHECKOUT` compares this checkout with another one
and needs that checkout. Earlier measurements, with the state of the code they
were taken on, are in [CHANGELOG.md](../CHANGELOG.md).
"""


def _markers(name):
    return f"<!-- benchmark {name} -->", f"<!-- end {name} -->"


def read_sections(text):
    """``{name: body}`` of the sections in an existing document."""
    out = {}
    for m in re.finditer(r"<!-- benchmark (\S+) -->\n(.*?)<!-- end \1 -->", text, flags=re.S):
        out[m.group(1)] = m.group(2)
    return out


def run_section(command, *, python=sys.executable, timeout=None):
    """The standard output of ``python command`` run from the repository root; raises on failure."""
    argv = [python] + shlex.split(command)
    proc = subprocess.run(argv, cwd=ROOT, stdout=subprocess.PIPE, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"{command}: exit status {proc.returncode}")
    return proc.stdout if proc.stdout.endswith("\n") else proc.stdout + "\n"


def document(bodies):
    parts = [INTRO]
    for name, _ in SECTIONS:
        if name in bodies:
            start, end = _markers(name)
            parts.append(f"{start}\n{bodies[name]}{end}\n")
    return "\n".join(parts)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", help="comma-separated section names to rerun (default: all)")
    p.add_argument("--list", action="store_true", help="print the sections and their commands")
    p.add_argument("-o", "--output", default=DOC)
    args = p.parse_args(argv)
    names = [n for n, _ in SECTIONS]
    if args.list:
        for name, command in SECTIONS:
            print(f"{name:<14} python3 {command}")
        return 0
    only = names if not args.only else [n for n in args.only.split(",") if n]
    unknown = [n for n in only if n not in names]
    if unknown:
        p.error(f"unknown section(s) {', '.join(unknown)}; known: {', '.join(names)}")
    bodies = read_sections(open(args.output).read()) if os.path.exists(args.output) else {}
    for name, command in SECTIONS:
        if name in only:
            print(f"benchmarks_md: {name}: python3 {command}", file=sys.stderr, flush=True)
            bodies[name] = run_section(command)
            _write(args.output, document(bodies))          # after each section: a failure keeps the others
    _write(args.output, document(bodies))
    print(f"benchmarks_md: wrote {args.output}", file=sys.stderr)
    return 0


def _write(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


if __name__ == "__main__":
    sys.exit(main())
