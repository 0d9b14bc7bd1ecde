"""A headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``), network off.

Just enough of the protocol for the page tests: open a ``file://`` URL with
the network emulated offline, collect console errors, uncaught exceptions
and error log entries, and every request that is not ``file:``/``data:``,
evaluate JavaScript and take a screenshot.
"""

import base64
import fcntl
import json
import os
import queue
import shutil
import subprocess
import tempfile
import threading
import time

NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")
_LOCAL = ("file:", "data:", "about:", "blob:")


def find():
    """The Chromium executable, or None; ``$REGRID_CHROMIUM`` (a name or path) replaces the search."""
    if os.environ.get("REGRID_CHROMIUM"):
        return shutil.which(os.environ["REGRID_CHROMIUM"])
    for name in NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def required():
    """True under ``CI=true`` (``.ci/run`` sets it): a missing Chromium fails the page tests there."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


class Browser:
    """One headless Chromium process; use as a context manager."""

    def __init__(self, executable, *, width=900, height=700):
        self.width, self.height = width, height
        self._profile = tempfile.mkdtemp(prefix="regrid-chromium-")
        cmd_r, self._cmd_w = os.pipe()
        self._out_r, out_w = os.pipe()

        def child_fds():                          # Chromium reads commands on fd 3, writes replies on fd 4
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (cmd_r, out_w)]     # clear of 3 and 4
            for fd, target in zip(high, (3, 4)):
                os.dup2(fd, target)               # inheritable, unlike os.pipe()'s ends

        args = [executable, "--headless", "--remote-debugging-pipe", "--no-sandbox", "--no-first-run",
                "--disable-gpu", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                "--allow-file-access-from-files", "--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND",
                f"--user-data-dir={self._profile}", f"--window-size={width},{height}", "about:blank"]
        self._proc = subprocess.Popen(args, preexec_fn=child_fds, close_fds=False, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(cmd_r)
        os.close(out_w)
        self._messages = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self._next = 0
        self.events = []

    def _read(self):
        buf = b""
        while True:
            chunk = os.read(self._out_r, 1 << 16)
            if not chunk:
                self._messages.put(None)
                return
            buf += chunk
            *done, buf = buf.split(b"\0")
            for raw in done:
                self._messages.put(json.loads(raw))

    def send(self, method, params=None, *, session=None, timeout=60):
        self._next += 1
        msg = {"id": self._next, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._cmd_w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._messages.get(timeout=max(deadline - time.monotonic(), 0.01))
            if reply is None:
                raise RuntimeError("chromium exited")
            if reply.get("id") == self._next:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method, *, timeout=60):
        for e in self.events:
            if e.get("method") == method:
                return e
        deadline = time.monotonic() + timeout
        while True:
            e = self._messages.get(timeout=max(deadline - time.monotonic(), 0.01))
            if e is None:
                raise RuntimeError("chromium exited")
            self.events.append(e)
            if e.get("method") == method:
                return e

    def open(self, url, *, settle=0.5):
        """Open ``url`` offline in a fresh tab; returns a :class:`Page` (``load_seconds``: navigation to load event)."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Log", "Page", "Network"):
            self.send(f"{domain}.enable", session=session)
        self.send("Network.emulateNetworkConditions", {"offline": True, "latency": 0, "downloadThroughput": -1,
                                                       "uploadThroughput": -1}, session=session)
        self.send("Emulation.setDeviceMetricsOverride", {"width": self.width, "height": self.height,
                                                         "deviceScaleFactor": 1, "mobile": False}, session=session)
        self.events.clear()
        t0 = time.monotonic()
        self.send("Page.navigate", {"url": url}, session=session)
        self.wait_event("Page.loadEventFired")
        page = Page(self, session)
        page.load_seconds = time.monotonic() - t0            # navigation to the load event
        time.sleep(settle)
        return page

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._proc.kill()
        self._proc.wait()
        os.close(self._cmd_w)
        shutil.rmtree(self._profile, ignore_errors=True)


class Page:
    def __init__(self, browser, session):
        self.browser, self.session = browser, session

    def evaluate(self, expression):
        r = self.browser.send("Runtime.evaluate", {"expression": expression, "returnByValue": True},
                              session=self.session)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def screenshot(self):
        """PNG bytes of the viewport."""
        data = self.browser.send("Page.captureScreenshot", {"format": "png"}, session=self.session)["data"]
        return base64.b64decode(data)

    def errors(self):
        """Console errors, uncaught exceptions and error log entries of this page so far."""
        self.evaluate("0")                        # drain pending events
        out = []
        for e in self.browser.events:
            if e.get("sessionId") != self.session:
                continue
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.exceptionThrown":
                out.append(p["exceptionDetails"].get("exception", {}).get("description")
                           or p["exceptionDetails"].get("text"))
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append(" ".join(str(a.get("value", a.get("description"))) for a in p.get("args", [])))
            elif m == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append(p["entry"].get("text"))
        return out

    def remote_requests(self):
        """URLs the page asked for that are not local (file:, data:, about:, blob:)."""
        return [e["params"]["request"]["url"] for e in self.browser.events
                if e.get("sessionId") == self.session and e.get("method") == "Network.requestWillBeSent"
                and not e["params"]["request"]["url"].startswith(_LOCAL)]
