"""Own image code against scikit-image: local maxima, and the super-resolution's periodic registration.

Usage:
    python3 benchmarks/peaks.py [--size 256] [--repeats 20] [--seed 0]

1. regrid.image_sampling.local_maxima against skimage.feature.peak_local_max.

On the kinds of maps the stages search (a smooth random field like a
correlation map, the same with plateaus from clipping, and a lattice of equal
peaks: ties), with each stage's neighbourhood (square windows of side 3 and 5,
a disc of radius 4), prints per case the median time of each and their
agreement: the peaks both find, the helper's alone and peak_local_max's alone.
peak_local_max is called as near to the helper as it allows
(``footprint``, ``min_distance=1``, ``exclude_border=False``, no threshold).
Where "helper only" or "skimage only" is not 0 the two find different peaks
(peak_local_max drops the pixels at the map's minimum: its threshold is
strict; and it extends the map by "nearest", which differs from the
helper's -inf border under a non-square footprint).

2. regrid.applications.super_resolution.periodic_shift (circular
cross-correlation, parabolic sub-sample peak) against
skimage.registration.phase_cross_correlation (``normalization=None`` and the
default phase correlation, ``upsample_factor=20``) on a periodic element
(R x R samples) and its copy shifted by a known fraction of a sample (a
Fourier shift), with noise: the median shift error in samples and the
median time of each.
"""

import argparse
import time

import numpy as np
from scipy import ndimage
from skimage.feature import peak_local_max
from skimage.registration import phase_cross_correlation

from regrid.applications.super_resolution import periodic_shift
from regrid.image_sampling import local_maxima


def _maps(size, rng):
    smooth = ndimage.gaussian_filter(rng.standard_normal((size, size)), 3.0)
    clipped = np.minimum(smooth, np.quantile(smooth, 0.97))
    y, x = np.mgrid[0:size, 0:size]
    lattice = np.cos(2 * np.pi * x / 12.0) + np.cos(2 * np.pi * y / 12.0)
    masked = np.where(np.hypot(x - size / 2, y - size / 2) < 0.4 * size, smooth, -np.inf)
    return {"smooth field": smooth, "clipped (plateaus)": clipped, "lattice (ties)": np.round(lattice, 6),
            "masked (-inf off)": masked}


def _footprints():
    o = np.arange(-4, 5)
    disc = np.hypot(*np.meshgrid(o, o, indexing="ij")) <= 4
    return {"3 x 3": np.ones((3, 3), bool), "5 x 5": np.ones((5, 5), bool), "disc r=4": disc}


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    print(f"{'map':20s} {'window':9s} {'helper ms':>10s} {'skimage ms':>11s} {'both':>6s} "
          f"{'helper only':>12s} {'skimage only':>13s}")
    for name, image in _maps(args.size, rng).items():
        for wname, fp in _footprints().items():
            mine = local_maxima(image, footprint=fp)
            theirs = np.zeros(image.shape, bool)
            theirs[tuple(peak_local_max(image, footprint=fp, min_distance=1, exclude_border=False).T)] = True
            t_mine = _median_time(lambda: local_maxima(image, footprint=fp), args.repeats)
            t_theirs = _median_time(
                lambda: peak_local_max(image, footprint=fp, min_distance=1, exclude_border=False), args.repeats)
            print(f"{name:20s} {wname:9s} {1e3 * t_mine:10.2f} {1e3 * t_theirs:11.2f} {int((mine & theirs).sum()):6d} "
                  f"{int((mine & ~theirs).sum()):12d} {int((theirs & ~mine).sum()):13d}")
    _registration_table(rng, args.repeats)


def _shifted(A, shift):
    """`A` sampled at ``s + shift`` (periodic, a Fourier shift; shift in samples, (rows, columns))."""
    fr, fc = np.meshgrid(np.fft.fftfreq(A.shape[0]), np.fft.fftfreq(A.shape[1]), indexing="ij")
    return np.real(np.fft.ifft2(np.fft.fft2(A) * np.exp(2j * np.pi * (fr * shift[0] + fc * shift[1]))))


def _registration_table(rng, repeats, R=64, n_cases=20):
    print()
    print(f"{'registration (R = ' + str(R) + ')':34s} {'median error (samples)':>23s} {'median ms':>10s}")
    own = {"own (parabola)": lambda A, B: periodic_shift(A, B)[::-1]}
    for norm in (None, "phase"):
        own[f"skimage ({norm or 'plain'}, x20)"] = (
            lambda A, B, n=norm: phase_cross_correlation(A, B, upsample_factor=20, normalization=n)[0])
    errors = {k: [] for k in own}
    times = {k: [] for k in own}
    for _ in range(n_cases):
        A = ndimage.gaussian_filter(rng.standard_normal((R, R)), 2.0, mode="wrap")
        truth = rng.uniform(-8, 8, size=2)
        B = _shifted(A, truth) + 0.05 * A.std() * rng.standard_normal((R, R))
        for name, fn in own.items():
            found = np.asarray(fn(A, B), float)
            errors[name].append(float(np.hypot(*(((found - truth) + R / 2) % R - R / 2))))
            times[name].append(_median_time(lambda: fn(A, B), max(1, repeats // 4)))
    for name in own:
        print(f"{name:34s} {np.median(errors[name]):23.3f} {1e3 * np.median(times[name]):10.2f}")


if __name__ == "__main__":
    main()
