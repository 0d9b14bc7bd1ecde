"""Rows of parts (a file sorter's dividers) on the parts families and their negatives.

Usage: python3 benchmarks/parts.py [--seeds 0-5,10-19]
       [--families parts_family,parts_rows_family,parts_ring_family,parts_lattice_family,
                   parts_rings_family,parts_negative_family,parts_ring_negative_family]
       [--n-vertices 20000] [--n-landmarks 300] [--rows] [--markdown]

Per family: seeds run, the seeds right (positives: one grid per true row, each a frieze found from
the parts, its element count exact, no other grid; a rack: one lattice of every post; a ring: one
rotational grid of the exact order, of as many rings as the truth (two concentric rings: one grid);
negatives: no grid), the mean over seeds of the worst row's node recall and precision, and the
worst pitch error (for a ring, of its angular step; :func:`regrid.evaluation.score_detection` and
:func:`regrid.evaluation.score_rotational`), the mean seconds of the whole detection and of its
parts stage; ``--rows`` prints one row per seed first. The parts numbers in CHANGELOG.md and
docs/algorithm.md come from this script.
"""

import argparse
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _markdown import Report, add_option  # noqa: E402

from regrid import detect_regularity, synthetic  # noqa: E402
from regrid.errors import RegridWarning  # noqa: E402
from regrid.evaluation import score_detection, score_rotational  # noqa: E402


def _seeds(text):
    """Seeds from ``"0-5,10,12"``: comma-separated seeds and inclusive ranges."""
    out = []
    for item in text.split(","):
        a, _, b = item.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def _run(family, seed, args):
    shape = synthetic.make_parts(family, seed=seed, n_vertices=args.n_vertices)
    t0 = time.perf_counter()
    with warnings.catch_warnings():  # the parts are components of their own: the lattice stage says so
        warnings.simplefilter("ignore", RegridWarning)
        result = detect_regularity(shape.V, shape.F, n_landmarks=args.n_landmarks, seed=seed)
    row = {"seconds": time.perf_counter() - t0, "stage": result.timings.get("parts", 0.0), "reason": result.reason,
           "found": [(g.kind, len(g.ij), bool(g.info.get("parts"))) for g in result.grids] if result.detected else [],
           "truth": f"{shape.params['n_parts']} {shape.params['kind']}s"}
    if shape.lattices and shape.lattices[0].kind == "rotational":  # one grid of the rings, its order exact
        m = score_rotational(shape, result)
        rings = len(np.unique(np.asarray(shape.lattices[0].ij)[:, 1]))
        row.update(recall=m["recall"], precision=m["precision"], length_error=m["step_error"],
                   ok=row["found"] == [("rotational", len(shape.lattices[0].ij), True)] and m["order_ok"]
                   and len(result.grids[0].radii) == rings)
    elif shape.lattices:  # one frieze per true row (a rack: one lattice), the longest first
        score = score_detection(shape, result)
        ms = score["lattices"]
        want = sorted(((lat.kind, len(lat.ij), True) for lat in shape.lattices), key=lambda f: -f[1])
        row.update(recall=min(m["recall"] for m in ms), precision=min(m["precision"] for m in ms),
                   length_error=max(m["length_error"] for m in ms),
                   ok=sorted(row["found"], key=lambda f: -f[1]) == want and score["spurious_grids"] == 0)
    else:
        row["ok"] = not result.detected
    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-5")
    parser.add_argument("--families", default=",".join(synthetic.PARTS_FAMILIES + synthetic.PARTS_NEGATIVE_FAMILIES))
    parser.add_argument("--n-vertices", type=int, default=20_000)
    parser.add_argument("--n-landmarks", type=int, default=300)
    parser.add_argument("--rows", action="store_true", help="one row per seed before the summary")
    add_option(parser)
    args = parser.parse_args()
    out = Report(args.markdown, f"Rows of parts ({args.n_vertices:,} vertices, seeds {args.seeds})")
    rows = {}
    per_seed = out.table(["family", "seed", "truth", "found", "recall", "prec.", "pitch %", "s", "reason"]) \
        if args.rows else None
    for family in args.families.split(","):
        rows[family] = []
        for seed in _seeds(args.seeds):
            r = _run(family, seed, args)
            rows[family].append(r)
            if per_seed is not None:
                found = ", ".join(f"{k} {n}{' (parts)' if p else ''}" for k, n, p in r["found"]) or "none"
                per_seed.row(family, seed, r["truth"], found, f"{r.get('recall', np.nan):.3f}",
                             f"{r.get('precision', np.nan):.3f}", f"{100 * r.get('length_error', np.nan):.2f}",
                             f"{r['seconds']:.1f}", r["reason"][-90:] if not r["ok"] else "")
    t = out.table(["family", "seeds", "right", "recall", "precision", "worst pitch %", "s", "parts stage s"])
    for family, rs in rows.items():
        mean = lambda key: f"{np.mean([r[key] for r in rs]):.3f}" if key in rs[0] else "-"  # noqa: E731
        worst = f"{100 * max(r['length_error'] for r in rs):.2f}" if "length_error" in rs[0] else "-"
        t.row(family, len(rs), f"{sum(r['ok'] for r in rs)}/{len(rs)}", mean("recall"), mean("precision"), worst,
              f"{np.mean([r['seconds'] for r in rs]):.1f}", f"{np.mean([r['stage'] for r in rs]):.2f}")
    out.note("right: positives one frieze per true row, found from the parts with the exact count, and no "
             "other grid (a rack: one lattice of every post; a ring: one rotational grid of the exact order, "
             "concentric rings one grid of as many rings); "
             "negatives no grid. recall, "
             "precision: the worst row's, averaged over the seeds; pitch %: a ring's angular step")


if __name__ == "__main__":
    main()
