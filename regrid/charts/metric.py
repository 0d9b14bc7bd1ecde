"""When two charts' lattices are one: the largest metric difference, under an integer basis change, they
may have (the comparison itself is :func:`regrid.lattice.basis_change_errors` and :func:`~regrid.lattice.metric_gap`)."""

#: Two charts' lattices differing more in metric are not one lattice. Calibrated on: tube and capped families
#: seeds 0-2 (their tests); held out: the stitched grids' metric spread, ``benchmarks/accuracy.py --split heldout``.
SAME_METRIC = 0.25
