"""Progress reporting: a ``progress(fraction, message)`` callable, never printing."""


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
