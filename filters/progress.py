"""The command line's progress bar: ``progress(fraction, message)`` drawn on stderr, silent off a TTY."""

import sys

__all__ = ["ProgressBar"]


class ProgressBar:
    """A small progress bar on stderr: ``progress(fraction, message)``; silent off a TTY or quiet."""

    def __init__(self, *, quiet=False, stream=None, width=28, prefix=""):
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = not quiet and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.width = width
        self.prefix = prefix
        self._last = -1.0

    def __call__(self, fraction, message=""):
        if not self.enabled:
            return
        fraction = min(max(float(fraction), 0.0), 1.0)
        if fraction - self._last < 0.005 and fraction < 1.0:
            return
        self._last = fraction
        n = int(round(fraction * self.width))
        text = f"\r{self.prefix}[{'#' * n}{'.' * (self.width - n)}] {fraction * 100:5.1f}% {message[:40]:<40}"
        self.stream.write(text)
        self.stream.flush()

    def close(self):
        if self.enabled and self._last >= 0:
            self.stream.write("\n")
            self.stream.flush()
        self._last = -1.0
