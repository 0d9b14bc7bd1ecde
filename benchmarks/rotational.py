"""Rotational repetition on the rotational families and their negatives.

Usage: python3 benchmarks/rotational.py [--seeds 0-9] [--families rosette_family,...] [--n-vertices 20000]
       [--n-landmarks 300] [--rows] [--markdown]

Per family: seeds run, the seeds whose grid is rotational with the exact order (negatives: the
seeds with no grid), the mean node recall and precision (a node matches within 0.35 of the inner
ring's chord, in 3D), the worst angle-step error (%) and the mean seconds of the whole detection
and of its rotational search; ``--rows`` prints one row per seed first. Also ``hexagonal`` (a
hexagonal lattice of bumps, 10 mm, :func:`regrid.synthetic.stamped_sheet`): the seeds that are still
one lattice and no rotational grid; and ``bond_family`` (an irregular brick bond, a negative: a
staggered course seats six bricks about a gap at nearly equal angles): the seeds with no grid.
The rotational numbers in CHANGELOG.md come from this script.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _markdown import Report, add_option  # noqa: E402

from regrid import detect_regularity, synthetic  # noqa: E402
from regrid.evaluation import score_rotational  # noqa: E402

KINDS = "lattice,rotational"


def _seeds(text):
    if "-" in text:
        a, b = (int(x) for x in text.split("-"))
        return list(range(a, b + 1))
    return [int(s) for s in text.split(",")]


def _run(family, seed, args):
    if family == "hexagonal":
        shape = synthetic.stamped_sheet(generators=((10.0, 0.0), (5.0, 5.0 * np.sqrt(3))), n_vertices=args.n_vertices,
                                        seed=seed, name="hexagonal")
    elif family == "bond_family":
        shape = synthetic.make_family(family, seed=seed, n_vertices=args.n_vertices)
    else:
        shape = synthetic.make_rotational(family, seed=seed, n_vertices=args.n_vertices)
    t0 = time.perf_counter()
    result = detect_regularity(shape.V, shape.F, n_landmarks=args.n_landmarks, seed=seed, kinds=KINDS)
    seconds = time.perf_counter() - t0
    row = {"seconds": seconds, "search": result.timings.get("rotational", 0.0), "reason": result.reason,
           "kinds": [g.kind for g in result.grids] if result.detected else []}
    if family == "hexagonal":
        row["ok"] = row["kinds"] == ["lattice"]
    elif shape.lattices:
        m = score_rotational(shape, result)
        row.update(m, ok=m["kind_ok"] and m["order_ok"], true_order=shape.params["rotational"]["order"],
                   rings=shape.params["rotational"]["rings"], bend=shape.params["bend"])
    else:
        row["ok"] = not result.detected
    return row


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--families", default=",".join(synthetic.ROTATIONAL_FAMILIES
                                                       + synthetic.ROTATIONAL_NEGATIVE_FAMILIES
                                                       + ("hexagonal", "bond_family")))
    parser.add_argument("--n-vertices", type=int, default=20_000)
    parser.add_argument("--n-landmarks", type=int, default=300)
    parser.add_argument("--rows", action="store_true", help="one row per seed before the summary")
    add_option(parser)
    args = parser.parse_args()
    seeds = _seeds(args.seeds)
    out = Report(args.markdown, f"Rotational repetition ({args.n_vertices:,} vertices, kinds {KINDS})")
    rows = {}
    per_seed = out.table(["family", "seed", "truth", "found", "recall", "prec.", "step %", "s", "reason"]) \
        if args.rows else None
    for family in args.families.split(","):
        rows[family] = []
        for seed in seeds:
            r = _run(family, seed, args)
            rows[family].append(r)
            if per_seed is not None:
                truth = f"{r['true_order']}x{r['rings']} {r['bend']}" if "true_order" in r else "-"
                found = f"{r['kind']} {r['order']}" if "order" in r else ",".join(r["kinds"]) or "none"
                per_seed.row(family, seed, truth, found, f"{r.get('recall', float('nan')):.3f}",
                             f"{r.get('precision', float('nan')):.3f}", f"{100 * r.get('step_error', np.nan):.2f}",
                             f"{r['seconds']:.1f}", r["reason"] if not r["ok"] else "")
    t = out.table(["family", "seeds", "kind/order right", "recall", "precision", "worst step %", "s", "search s"])
    for family, rs in rows.items():
        mean = lambda key: f"{np.mean([r[key] for r in rs]):.3f}" if key in rs[0] else "-"  # noqa: E731
        worst = f"{100 * max(r['step_error'] for r in rs):.2f}" if "step_error" in rs[0] else "-"
        t.row(family, len(rs), f"{sum(r['ok'] for r in rs)}/{len(rs)}", mean("recall"), mean("precision"), worst,
              f"{np.mean([r['seconds'] for r in rs]):.1f}", f"{np.mean([r['search'] for r in rs]):.2f}")
    out.note("negatives (annulus_bumps_family, single_boss_family, bond_family): 'right' counts the seeds with no grid; "
             "hexagonal: the seeds that are one lattice and no rotational grid")


if __name__ == "__main__":
    main()
