"""Fingerprints of the detection on fixed inputs, to show a refactor changes nothing.

Usage: python3 tools/fingerprint.py [--n-vertices 20000] [-o OUT.json] [--compare BASE.json]

Runs ``detect_regularity`` in this process on the named shapes, one draw of
each synthetic family (open, closed, near-regular, frieze, rotational, negative) and
prints one line per input: the grids (kind, element count, generators to 1e-9)
and a SHA-256 of the per-vertex labels. ``--compare`` exits 1 and names every
input whose fingerprint differs from a stored one (written by ``-o``).
"""

import argparse
import hashlib
import json
import sys

import numpy as np

from regrid import detect_regularity, synthetic


def inputs(n):
    """``(name, V, F, kinds)`` for every fingerprinted input."""
    for name in synthetic.NAMES:
        s = synthetic.make(name, n_vertices=n)
        yield name, s.V, s.F, "lattice"
    for name in synthetic.FAMILIES + synthetic.NEARREGULAR_FAMILIES + synthetic.NEGATIVE_FAMILIES:
        s = synthetic.make_family(name, seed=1, n_vertices=n)
        yield f"{name}:1", s.V, s.F, "lattice"
    for name in synthetic.FRIEZE_FAMILIES:
        s = synthetic.make_family(name, seed=1, n_vertices=n)
        yield f"{name}:1", s.V, s.F, "lattice,frieze"
    for name in synthetic.CLOSED_FAMILIES:
        s = synthetic.make_closed(name, seed=0, n_vertices=n)
        yield f"{name}:0", s.V, s.F, "lattice"
    for name in synthetic.ROTATIONAL_FAMILIES + synthetic.ROTATIONAL_NEGATIVE_FAMILIES:
        s = synthetic.make_rotational(name, seed=1, n_vertices=n)
        yield f"{name}:1", s.V, s.F, "lattice,frieze,rotational"


def fingerprint(result):
    """A JSON-able summary of `result` that changes with any label or lattice."""
    labels = np.ascontiguousarray(np.asarray(result.labels, dtype=np.int64))
    grids = [{"kind": getattr(g, "kind", "lattice"), "elements": int(len(g.ij)),
              "generators": np.round(np.asarray(g.generators, dtype=float), 9).tolist()}
             for g in result.grids]
    return {"detected": bool(result.detected), "grids": grids,
            "labels": hashlib.sha256(labels.tobytes()).hexdigest()[:16]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-vertices", type=int, default=20_000)
    ap.add_argument("-o", "--output")
    ap.add_argument("--compare")
    args = ap.parse_args(argv)
    out = {}
    for name, V, F, kinds in inputs(args.n_vertices):
        out[name] = fingerprint(detect_regularity(V, F, kinds=kinds))
        g = out[name]["grids"]
        print(f"{name:24s} {len(g)} grid(s) {[x['elements'] for x in g]} labels {out[name]['labels']}", flush=True)
    if args.output:
        with open(args.output, "w") as fh:
            json.dump(out, fh, indent=1, sort_keys=True)
    if args.compare:
        with open(args.compare) as fh:
            base = json.load(fh)
        changed = sorted(k for k in set(base) | set(out) if base.get(k) != out.get(k))
        print("identical" if not changed else "CHANGED: " + ", ".join(changed))
        return 1 if changed else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
