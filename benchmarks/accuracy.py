"""Detection accuracy on the synthetic shapes, and the margins of the decision rules.

Usage: python3 benchmarks/accuracy.py [--split calibration|heldout] [--draws N] [--seeds 0,1,2]
                                      [--kinds NAME,...] [--n-vertices 50000] [--n-landmarks 500]
                                      [--landmark-seed 0|draw] [--grid-kinds lattice,...] [--markdown]

Splits:
  calibration (default): the named shapes and the sheet families on --seeds
      (0,1,2), the draws the thresholds were set on and the tests assert.
  heldout: seeds 1000, 1001, ... (--draws of them, 20 by default) of every
      family and negative kind, never used for a calibration or a test:
      the sheet families, the near-regular families, the closed families
      (tube, capped tube, tyre, cup, slab; the fully patterned torus has no
      lattice to score and is left out), and as negatives random bumps, a
      noisy plain sheet, irregular bonds and the closed negatives
      (``make_closed(elements="plain" | "random")``).
--kinds picks kinds (``family``, ``family/plain``, ``family/random``, ``family/bond``, a named shape);
the split then gives only the seeds. --grid-kinds is the detection's ``kinds`` (the kinds of grid
searched, default ``lattice`` as ``detect_regularity``'s): with friezes or rotational grids searched
too, a lattice shape's extra frieze or ring counts as a spurious grid, a negative's as its nodes.

Per draw and true lattice: generator length error (max over the two sorted
lengths, %), angle error (degrees), node recall and precision (a node matches
within 0.35 x the shortest true generator, in 3D), lattice-cell label IoU,
elements in the wrong grid; for a negative the grids and nodes found (the bar
is 0). Then the worst per kind against the families' bars (lattice 2 % /
1.5 degrees, recall >= 0.85, precision >= 0.9, IoU >= 0.7, no element in the
wrong grid, no spurious grid; negatives 0 nodes), and per decision rule the
values on positives and negatives and the margin to its threshold:

- generator confidence (``find_generators``, >= 0.3): positives the found
  grids' (median over charts), negatives the highest of any search;
- validated lattice neighbours per node (``MIN_DEGREE``): positives their
  grids', negatives the highest of any validation with enough nodes;
- lattice share (``MIN_LATTICE_SHARE``): positives their grids' (stitched
  grids the median of their charts), negatives the highest of any grid judged;
  the windows searched with a known lattice (along a band: tubes, tyres,
  cups) are listed apart (every share seen there, kept or rejected);
- the global flattening's distortion (``MAX_GLOBAL_DISTORTION``): sheets
  stay global below it, tubes (two boundaries) take charts above it;
- the metric spread of a stitched grid over its charts (``regrid.charts.SAME_METRIC``).

The rule values are recorded by wrapping the pipeline's own functions in this
process (nothing in regrid changes). A margin is ``min(positives) - threshold``
and ``threshold - max(negatives)``: negative means a draw on the wrong side.
"""

import argparse
import re
import sys
import time
from collections import defaultdict

import numpy as np
from _markdown import add_option, preamble

from regrid import arbitration, charts, detect_regularity, pipeline, search, synthetic
from regrid.evaluation import score_detection
from regrid.validation import MIN_DEGREE, MIN_LATTICE_SHARE

#: Named negatives beyond synthetic.NAMES: name -> (named shape, overrides).
EXTRA = {"plain_noise": ("plain", {"noise": 0.7})}
#: The families' bars (tests/regrid/test_detection_families.py).
BARS = {"length_error": 0.02, "angle_error_deg": 1.5, "recall": 0.85, "precision": 0.9, "iou": 0.7}
CONFIDENCE = 0.3  # find_generators' min_confidence
HELDOUT_FIRST_SEED = 1000
CLOSED_POSITIVES = ("tube_family", "capped_family", "tyre_family", "cup_family", "slab_family")
CLOSED_NEGATIVES = ("tube_family/plain", "tube_family/random", "tube_family/bond", "capped_family/random",
                    "tyre_family/plain", "tyre_family/random", "tyre_family/bond", "torus_family/random",
                    "cup_family/plain", "slab_family/plain", "slab_family/random")


def heldout_kinds():
    return (synthetic.FAMILIES + synthetic.NEARREGULAR_FAMILIES + synthetic.FLARED_FAMILIES + CLOSED_POSITIVES
            + ("random_bumps", "plain_noise") + synthetic.NEGATIVE_FAMILIES + CLOSED_NEGATIVES)


def calibration_kinds():
    return synthetic.NAMES + tuple(EXTRA) + synthetic.FAMILIES + synthetic.NEGATIVE_FAMILIES


def make_shape(kind, seed, n_vertices):
    """The synthetic shape of `kind` (a named shape, a family, or ``closed_family/plain|random``)."""
    name, _, elements = kind.partition("/")
    if name in synthetic.CLOSED_FAMILIES:
        return synthetic.make_closed(name, seed=seed, n_vertices=n_vertices, elements=elements or "lattice")
    if name in (synthetic.FAMILIES + synthetic.NEGATIVE_FAMILIES + synthetic.NEARREGULAR_FAMILIES
                + synthetic.FLARED_FAMILIES):
        return synthetic.make_family(name, seed=seed, n_vertices=n_vertices)
    base, overrides = EXTRA.get(name, (name, {}))
    return synthetic.make(base, seed=seed, n_vertices=n_vertices, **overrides)


class _Recorder:
    """Wraps the pipeline's generator search, validation and lattice-share judgement to record their values."""

    def __init__(self):
        self.known = False
        self.reset()
        self._flat, self._find = pipeline._detect_flat, search.find_generators
        self._validate, self._explained = search.validate_elements, arbitration.reject_chance_alignments
        pipeline._detect_flat, search.find_generators = self.detect_flat, self.find_generators
        search.validate_elements, arbitration.reject_chance_alignments = self.validate, self.explained

    def reset(self):
        self.values = defaultdict(list)

    def restore(self):
        """Put the wrapped functions back."""
        pipeline._detect_flat, search.find_generators = self._flat, self._find
        search.validate_elements, arbitration.reject_chance_alignments = self._validate, self._explained

    def detect_flat(self, *args, **kwargs):
        before, self.known = self.known, kwargs.get("generators") is not None
        try:
            return self._flat(*args, **kwargs)
        finally:
            self.known = before

    def find_generators(self, *args, **kwargs):
        out = self._find(*args, **kwargs)
        self.values["confidence"].append(float(out.confidence))
        return out

    def validate(self, *args, **kwargs):
        out = self._validate(*args, **kwargs)
        info = out.info or {}
        if info.get("n_validated", 0) >= info.get("n_required", np.inf):
            self.values["degree"].append(float(info["mean_degree"]))
        return out

    def explained(self, *args, **kwargs):
        kept, rejected = self._explained(*args, **kwargs)
        shares = [float(e.info["lattice_share"]) for _, e, _ in kept] + [float(e.info["lattice_share"])
                                                                           for e in rejected]
        self.values["share_known" if self.known else "share"].extend(shares)
        return kept, rejected


def _distortion(result):
    """The global flattening's distortion, or the quick one that sent a tube to charts; None for closed shapes."""
    m = re.search(r"distorts its geodesics by ([0-9.]+)%", result.charts_why or "")
    if m:
        return float(m.group(1)) / 100.0
    if not result.charts and result.flattening is not None and np.isfinite(result.flattening.distortion):
        return float(result.flattening.distortion)
    return None


def run_draw(kind, seed, n_vertices, n_landmarks, recorder, landmark_seed=0, grid_kinds="lattice"):
    """Score one draw: a dict with the per-lattice scores and the rule values."""
    shape = make_shape(kind, seed, n_vertices)
    recorder.reset()
    t0 = time.perf_counter()
    result = detect_regularity(shape.V, shape.F, n_landmarks=n_landmarks, seed=landmark_seed, kinds=grid_kinds)
    seconds = time.perf_counter() - t0
    score = score_detection(shape, result)
    positive = bool(shape.lattices)
    row = {"kind": kind, "seed": seed, "positive": positive, "score": score, "seconds": seconds,
           "reason": result.reason, "distortion": _distortion(result),
           "tube": result.topology is not None and result.topology.kind == "annulus"}
    v = recorder.values
    if positive:
        row["confidence"] = [float(g.confidence) for g in result.grids]
        row["degree"] = [float(e.info["mean_degree"]) for e in result.elements if "mean_degree" in (e.info or {})]
        row["share"] = [float(e.info["lattice_share"]) for e in result.elements
                        if np.isfinite(e.info.get("lattice_share", np.nan))]
        row["metric_spread"] = [float(g.info["metric_spread"]) for g in result.grids if "metric_spread" in g.info]
    else:
        for key in ("confidence", "degree", "share"):
            row[key] = [max(v[key])] if v[key] else []
    row["share_known"] = list(v["share_known"])
    return row


def _bar_misses(m):
    misses = [k for k in ("length_error", "angle_error_deg") if not m[k] <= BARS[k]]
    misses += [k for k in ("recall", "precision", "iou") if not m[k] >= BARS[k]]
    return misses + (["wrong_grid"] if m["wrong_grid"] else [])


def _fmt(x, pct=False):
    if x is None or not np.isfinite(x):
        return "-"
    return f"{100 * x:.2f}" if pct else f"{x:.2f}"


def _table(header, rows, markdown):
    if markdown:
        out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
        return "\n".join(out)
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) if rows else len(str(h))
              for i, h in enumerate(header)]
    lines = ["  ".join(str(h).rjust(w) for h, w in zip(header, widths)), "  ".join("-" * w for w in widths)]
    lines += ["  ".join(str(c).rjust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def draws_table(rows, markdown):
    out = []
    for r in rows:
        s = r["score"]
        if not r["positive"]:
            out.append([r["kind"], r["seed"], "-", s["n_grids"], "", "", "", "", "", "", s["n_nodes"],
                        f"{r['seconds']:.0f}", "FALSE GRID" if s["n_nodes"] else r["reason"][:50]])
            continue
        for li, m in enumerate(s["lattices"]):
            miss = _bar_misses(m) + (["spurious"] if s["spurious_grids"] and li == 0 else [])
            out.append([r["kind"], r["seed"], li, "-" if m["grid"] is None else m["grid"],
                        _fmt(m["length_error"], True), _fmt(m["angle_error_deg"]), _fmt(m["recall"]),
                        _fmt(m["precision"]), _fmt(m["iou"]), m["wrong_grid"], m.get("n_found", 0),
                        f"{r['seconds']:.0f}", "misses " + ",".join(miss) if miss else ""])
    header = ["kind", "seed", "lattice", "grid", "len err %", "ang err", "recall", "precision", "IoU", "wrong",
              "nodes", "s", "note"]
    return _table(header, out, markdown)


def bars_table(rows, markdown):
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    out = []
    for kind in kinds:
        mine = [r for r in rows if r["kind"] == kind]
        if not mine[0]["positive"]:
            false = sum(r["score"]["n_nodes"] > 0 for r in mine)
            out.append([kind, len(mine), "", "", "", "", "", "", max(r["score"]["n_nodes"] for r in mine),
                        f"{false} of {len(mine)} with nodes"])
            continue
        ms = [m for r in mine for m in r["score"]["lattices"]]
        failed = sum(bool([k for m in r["score"]["lattices"] for k in _bar_misses(m)]) or
                     r["score"]["spurious_grids"] > 0 for r in mine)
        out.append([kind, len(mine), _fmt(max(m["length_error"] for m in ms), True),
                    _fmt(max(m["angle_error_deg"] for m in ms)), _fmt(min(m["recall"] for m in ms)),
                    _fmt(min(m["precision"] for m in ms)), _fmt(min(m["iou"] for m in ms)),
                    max(m["wrong_grid"] for m in ms), "", f"{failed} of {len(mine)} miss a bar"])
    header = ["kind", "draws", "worst len err % (<= 2)", "ang err (<= 1.5)", "recall (>= 0.85)",
              "precision (>= 0.9)", "IoU (>= 0.7)", "wrong", "negatives: most nodes (0)", "result"]
    return _table(header, out, markdown)


def _dist(values):
    v = np.sort(np.asarray(values, float))
    if not len(v):
        return "n=0", None, None
    return f"n={len(v)} min {v[0]:.3f} median {np.median(v):.3f} max {v[-1]:.3f}", v[0], v[-1]


def rules_table(rows, markdown):
    pos = [r for r in rows if r["positive"]]
    neg = [r for r in rows if not r["positive"]]
    spec = [  # rule, threshold, positives' values, negatives' values (the higher the more lattice-like)
        ("generator confidence >= 0.3", CONFIDENCE, [x for r in pos for x in r["confidence"]],
         [x for r in neg for x in r["confidence"]]),
        (f"lattice neighbours per node >= {MIN_DEGREE}", MIN_DEGREE, [x for r in pos for x in r["degree"]],
         [x for r in neg for x in r["degree"]]),
        (f"lattice share >= {MIN_LATTICE_SHARE}", MIN_LATTICE_SHARE, [x for r in pos for x in r["share"]],
         [x for r in neg for x in r["share"]]),
        (f"lattice share, windows with a known lattice >= {MIN_LATTICE_SHARE}", MIN_LATTICE_SHARE,
         [x for r in pos for x in r["share_known"]], [x for r in neg for x in r["share_known"]]),
    ]
    out = []
    for name, thr, p, n in spec:
        dp, pmin, _ = _dist(p)
        dn, _, nmax = _dist(n)
        out.append([name, dp, dn, "-" if pmin is None else f"{pmin - thr:+.3f}",
                    "-" if nmax is None else f"{thr - nmax:+.3f}",
                    f"{sum(x < thr for x in p)} / {sum(x >= thr for x in n)}"])
    # the switch: sheets (global) below the threshold, tubes (charts) above it; lower is more 'global'
    thr = charts.MAX_GLOBAL_DISTORTION
    sheets = [r["distortion"] for r in rows if r["distortion"] is not None and not r["tube"]]
    tubes = [r["distortion"] for r in rows if r["distortion"] is not None and r["tube"]]
    ds, _, smax = _dist(sheets)
    dt, tmin, _ = _dist(tubes)
    out.append([f"global flattening distortion <= {thr} (sheets global, tubes charts)", "sheets " + ds,
                "tubes " + dt, "-" if smax is None else f"{thr - smax:+.3f}",
                "-" if tmin is None else f"{tmin - thr:+.3f}",
                f"{sum(x > thr for x in sheets)} / {sum(x <= thr for x in tubes)}"])
    spread = [x for r in pos for x in r["metric_spread"]]
    dsp, _, spmax = _dist(spread)
    out.append([f"stitched grids' metric spread <= {charts.SAME_METRIC}", dsp, "",
                "-" if spmax is None else f"{charts.SAME_METRIC - spmax:+.3f}", "",
                f"{sum(x > charts.SAME_METRIC for x in spread)} / -"])
    header = ["rule", "positives", "negatives (closest to passing, per draw)", "margin positives",
              "margin negatives", "wrong side (pos / neg)"]
    return _table(header, out, markdown)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", choices=("calibration", "heldout"), default="calibration")
    parser.add_argument("--draws", type=int, default=20, help="heldout: seeds 1000 .. 1000 + draws - 1")
    parser.add_argument("--seeds", default="0,1,2", help="calibration: the seeds")
    parser.add_argument("--kinds", default="", help="comma-separated kinds of the split (default: all)")
    parser.add_argument("--n-vertices", type=int, default=50_000)
    parser.add_argument("--n-landmarks", type=int, default=500)
    parser.add_argument("--landmark-seed", choices=("0", "draw"), default="0",
                        help="the detection's landmark seed: 0, or the draw's seed (as the tests run)")
    parser.add_argument("--grid-kinds", default="lattice",
                        help="the detection's kinds of grid (lattice, frieze, rotational; comma-separated)")
    add_option(parser)
    args = parser.parse_args(argv)
    every = heldout_kinds() if args.split == "heldout" else calibration_kinds()
    kinds = [k for k in args.kinds.split(",") if k] or list(every)
    known = set(heldout_kinds() + calibration_kinds()) | {f"{n}/bond" for n in CLOSED_POSITIVES[:3]}
    unknown = [k for k in kinds if k not in known]
    if unknown:
        parser.error(f"--kinds: {', '.join(unknown)} unknown (kinds: {', '.join(sorted(known))})")
    if args.split == "heldout":
        if args.draws < 1:
            parser.error("--draws must be at least 1")
        seeds = list(range(HELDOUT_FIRST_SEED, HELDOUT_FIRST_SEED + args.draws))
    else:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    md = args.markdown
    if md:
        print(f"## Accuracy, {args.split} split: {len(kinds)} kinds, seeds {seeds[0]}-{seeds[-1]}, "
              f"{args.n_vertices:,} vertices, {args.n_landmarks} landmarks"
              + (f", grids of kinds {args.grid_kinds}" if args.grid_kinds != "lattice" else "") + "\n")
        print(preamble(None if argv is None else ["benchmarks/accuracy.py", *argv]))
    recorder = _Recorder()
    rows = []
    for kind in kinds:
        for seed in seeds:
            rows.append(run_draw(kind, seed, args.n_vertices, args.n_landmarks, recorder,
                                 landmark_seed=seed if args.landmark_seed == "draw" else 0,
                                 grid_kinds=args.grid_kinds))
            r = rows[-1]
            print(f"  {kind} {seed}: {r['score']['n_grids']} grids, {r['seconds']:.0f} s", file=sys.stderr, flush=True)
    title = "### " if md else ""
    print(f"{title}Draws\n")
    print(draws_table(rows, md))
    print(f"\n{title}Bars, worst over draws and lattices\n")
    print(bars_table(rows, md))
    print(f"\n{title}Decision rules: positives, negatives and the margin to each threshold\n")
    print(rules_table(rows, md))


if __name__ == "__main__":
    main()
