"""Progress reporting: a ``progress(fraction, message)`` callable, never printing."""

import threading


def _silent(fraction, message=""):
    pass


def as_progress(progress):
    """Return ``progress`` or a no-op callable when it is None."""
    return _silent if progress is None else progress


def subprogress(progress, lo, hi):
    """Map a stage's own [0, 1] progress onto [lo, hi] of its caller's."""
    progress = as_progress(progress)

    def report(fraction, message=""):
        progress(lo + (hi - lo) * min(max(fraction, 0.0), 1.0), message)

    return report


def shared_progress(progress, lo, hi, weights):
    """Progress callables for units run at once, their sum mapped onto [lo, hi] of `progress`.

    Unit k reports its own [0, 1] and counts ``weights[k] / sum(weights)``
    of the range; the caller sees the weighted sum, only as it grows, one
    report at a time (the units may report from several threads).
    """
    progress = as_progress(progress)
    w = [max(float(x), 0.0) for x in weights]
    total = sum(w) or 1.0
    done = [0.0] * len(w)
    shown = [lo]
    lock = threading.Lock()

    def unit(k):
        def report(fraction, message=""):
            with lock:
                done[k] = max(done[k], min(max(fraction, 0.0), 1.0))
                at = lo + (hi - lo) * sum(d * x for d, x in zip(done, w)) / total
                if at > shown[0]:
                    shown[0] = at
                    progress(at, message)

        return report

    return [unit(k) for k in range(len(w))]
