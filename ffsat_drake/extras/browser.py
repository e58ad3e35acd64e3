"""Stills of local HTML pages (the Meshcat replays of ``ffsat_drake.animation``) by Debian's
headless Chromium: for the tests, the README's pictures (``docs/make_images.py``) and notebooks.

:func:`screenshot_html` drives Chromium over the DevTools protocol on a pair of pipes
(``--remote-debugging-pipe``: no port, no extra package) and waits for facts, not for an amount of
time:

1. the page has loaded (``document.readyState`` is ``"complete"``) and every ``fetch()`` it made,
   and every read of those responses' bodies, has settled: a script that Chromium runs before the
   page's own counts them (a Meshcat page loads its whole scene and recording as ``fetch``es of
   ``data:`` URLs, after the load event);
2. on a Meshcat page, the recording is paused and set to ``recording_time`` (so the still does not
   depend on how far the page got playing it in real time), and two animation frames have passed
   with the scene redrawn;
3. then the tab is brought to the front (``Page.bringToFront``), a screencast is started
   (``Page.startScreencast``) and the screenshot taken (``Page.captureScreenshot``); the browser
   is closed cleanly (which completes the net log).

``Page.captureScreenshot`` returns once the browser has drawn a new frame of the tab, and on this
Chromium (Debian 156, the new headless mode) it does not always draw one: for a page with nothing
animating (no ``requestAnimationFrame`` loop, such as the tests' plain page), a capture requested
after the page has been still for a second or more never returned (every time, at 1, 3, 6, 12
and 25 s of stillness), and one requested at once hung in 3 runs of ~35 under load, with the page
visible, focused and answering animation frames. A running screencast makes the browser draw the
tab: the hung captures returned as soon as one was started, and with it none hung (60 runs of
the plain page under load, besides the stillness cases); bringing the tab to the front, as
Puppeteer does, alone cured only the first case.

Each step takes as long as the machine needs, within one overall ``timeout``. If that runs out,
Chromium exits, the page crashes or a DevTools call fails, ChromiumError says which step, after how
long, the page's last known state, the page's uncaught exceptions and the tail of Chromium's
stderr.

Chromium's own one-shot ``--screenshot --virtual-time-budget=MS`` is not used: it decides by
itself when the page is done, software-renders every animation frame of the budget (a 5 s budget
of a playing Meshcat page costs ~30 CPU-seconds), and now and then stops advancing virtual time
and idles until killed (measured here for the test's page: 14-54 s when it worked, and 4 runs of
7 still idle after 150 s); a loaded machine makes both worse.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import json
import math
import os
import select
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

#: The Chromium flags of :func:`screenshot_html`: headless, software WebGL (SwiftShader), no
#: first-run, sync, update or background traffic, and every host name unresolvable so that the
#: browser reaches no network at all (a page-initiated request then fails, visibly, in the net
#: log). A fresh ``--user-data-dir`` and ``--remote-debugging-pipe`` are added per call.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-default-apps",
    "--no-pings",
    "--disable-domain-reliability",
    "--hide-scrollbars",
    "--host-resolver-rules=MAP * ~NOTFOUND",
    # The page is never treated as hidden or in the background (no throttled timers or frames).
    "--disable-background-timer-throttling",
    "--disable-backgrounding-occluded-windows",
    "--disable-renderer-backgrounding",
)
#: Overall budget [s] of one :func:`screenshot_html` call. Measured on a 2-core machine with both
#: cores busy elsewhere: 7-14 s for the test's 1024x768 Meshcat page, 3-5 s for a plain page; a
#: wide margin over that, and a stuck call still ends within minutes.
DEFAULT_TIMEOUT = 240.0
#: How often [s] the page's loading state is read while waiting (latency only, not a deadline).
POLL_INTERVAL = 0.1
#: Time [s] Chromium is given to exit after ``Browser.close`` even when ``timeout`` is spent.
CLOSE_GRACE = 15.0
#: The screencast run during the capture: small, cheap frames (they are not acknowledged, so
#: Chromium sends one or two).
_SCREENCAST = {"format": "jpeg", "quality": 10, "maxWidth": 64, "maxHeight": 64}

#: Runs before the page's own scripts: counts the page's fetch()es and body reads that have not
#: settled yet. A count drops one macrotask after its promise settles, when the page's own
#: reactions to it (a then() that reads the body, or handles it) have run.
_INSTRUMENT = r"""
(() => {
  const s = { fetches: 0, pending: 0, failed: 0 };
  const track = (p) => {
    s.pending++;
    p.then(() => setTimeout(() => s.pending--, 0),
           () => setTimeout(() => { s.failed++; s.pending--; }, 0));
    return p;
  };
  const fetch0 = window.fetch;
  window.fetch = function (...args) { s.fetches++; return track(fetch0.apply(this, args)); };
  for (const name of ["arrayBuffer", "blob", "formData", "json", "text"]) {
    const read = Response.prototype[name];
    Response.prototype[name] = function (...args) { return track(read.apply(this, args)); };
  }
  window.__ffsat_state = () => ({ url: location.href, readyState: document.readyState, ...s });
})();
"""
_STATE = "window.__ffsat_state ? window.__ffsat_state() : {url: location.href, readyState: 'none'}"
#: Pauses a Meshcat page's recording at time T [s] (Meshcat clamps it to the recording), then
#: waits two animation frames: in the first the page's loop redraws the dirty scene.
_SHOW = r"""
(async (t) => {
  const frame = () => new Promise((done) => requestAnimationFrame(() => done()));
  const v = window.viewer, a = v && v.animator;
  const meshcat = !!(a && typeof a.seek === "function");
  if (meshcat) { a.pause(); a.seek(t); v.set_dirty(); }
  await frame(); await frame();
  return { meshcat, duration: meshcat ? a.duration : null, drawn: !(v && v.needs_render) };
})(%s)
"""


class ChromiumNotFoundError(RuntimeError):
    """No ``chromium`` executable on PATH (Debian: ``apt-get install chromium``)."""


class ChromiumError(RuntimeError):
    """Chromium did not deliver the screenshot; the message says at which step and why."""


def find_chromium() -> str | None:
    """The path of a Chromium executable on PATH (``chromium``, ``chromium-browser``), or None."""
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot_html(
    html: str | os.PathLike,
    png: str | os.PathLike,
    *,
    window_size: tuple[int, int] = (1024, 768),
    recording_time: float = 0.0,
    net_log: str | os.PathLike | None = None,
    timeout: float = DEFAULT_TIMEOUT,
) -> Path:
    """A PNG screenshot of the local page ``html`` by headless Chromium (``CHROMIUM_FLAGS``: a
    fresh profile, software WebGL, no network), ``window_size`` (width, height) pixels, taken once
    the page has loaded and drawn (the module docstring says how that is known). A Meshcat page's
    recording is shown paused at ``recording_time`` [s] (clamped to the recording's length).
    ``net_log``: also write Chromium's network log (JSON) there. ``timeout``: the budget [s] of
    the whole call. Returns ``png``.

    Raises ChromiumNotFoundError, FileNotFoundError for a missing page, or ChromiumError.
    """
    if not (math.isfinite(recording_time) and recording_time >= 0):
        raise ValueError(f"recording_time = {recording_time!r}; must be a finite number >= 0 [s]")
    chromium = find_chromium()
    if chromium is None:
        raise ChromiumNotFoundError("no chromium on PATH (Debian: apt-get install chromium)")
    html, png = Path(html).resolve(), Path(png).resolve()
    if not html.is_file():
        raise FileNotFoundError(f"no page to screenshot at {str(html)!r}")
    png.unlink(missing_ok=True)
    width, height = (int(n) for n in window_size)
    with tempfile.TemporaryDirectory(prefix="ffsat_chromium_") as tmp:
        command = [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={Path(tmp) / 'profile'}",
            f"--window-size={width},{height}",
            "--remote-debugging-pipe",
        ]
        if net_log is not None:
            command.append(f"--log-net-log={Path(net_log).resolve()}")
        command.append("about:blank")
        with _Browser(command, Path(tmp) / "stderr.log", timeout) as browser:
            browser.screenshot(html.as_uri(), png, (width, height), recording_time)
    return png


class _Browser:
    """One Chromium process and its DevTools pipe, under one deadline."""

    def __init__(self, command: list[str], stderr_path: Path, timeout: float):
        self.timeout = float(timeout)
        self.started = time.monotonic()
        self.deadline = self.started + self.timeout
        self.stderr_path = stderr_path
        self.exceptions: list[str] = []
        self.page_state: dict | None = None
        self.session: str | None = None
        self._next_id = 0
        self._buffer = bytearray()
        # Chromium reads commands on its fd 3 and writes answers on its fd 4. Bash puts the pipe
        # ends there (a preexec_fn is unsafe in a threaded process such as one with Meshcat; dash
        # takes no fd numbers above 9).
        to_chromium = [_high_fd(fd) for fd in os.pipe()]
        from_chromium = [_high_fd(fd) for fd in os.pipe()]
        child_in, child_out = to_chromium[0], from_chromium[1]
        script = f'exec "$0" "$@" 3<&{child_in} 4>&{child_out} {child_in}<&- {child_out}>&-'
        try:
            with open(stderr_path, "wb") as stderr:
                self.process = subprocess.Popen(
                    [shutil.which("bash") or "/bin/bash", "-c", script, *command],
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=stderr,
                    pass_fds=(child_in, child_out),
                    start_new_session=True,
                )
        except BaseException:
            for fd in (*to_chromium, *from_chromium):
                os.close(fd)
            raise
        os.close(child_in)
        os.close(child_out)
        self._write_fd, self._read_fd = to_chromium[1], from_chromium[0]

    def __enter__(self) -> _Browser:
        return self

    def __exit__(self, *exc) -> None:
        with contextlib.suppress(ProcessLookupError):  # the browser's helpers too
            os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait()
        os.close(self._write_fd)
        os.close(self._read_fd)

    # -- the steps ----------------------------------------------------------------------------

    def screenshot(self, url: str, png: Path, size: tuple[int, int], recording_time: float):
        stage = "starting"
        targets = self.call("Target.getTargets", stage=stage)["targetInfos"]
        pages = [t["targetId"] for t in targets if t["type"] == "page"]
        if pages:
            target = pages[0]
        else:
            target = self.call("Target.createTarget", {"url": "about:blank"}, stage=stage)
            target = target["targetId"]
        attach = {"targetId": target, "flatten": True}
        self.session = self.call("Target.attachToTarget", attach, stage=stage)["sessionId"]
        for method, params in (
            ("Page.enable", {}),
            ("Runtime.enable", {}),
            ("Page.addScriptToEvaluateOnNewDocument", {"source": _INSTRUMENT}),
            (
                "Emulation.setDeviceMetricsOverride",
                {"width": size[0], "height": size[1], "deviceScaleFactor": 1, "mobile": False},
            ),
        ):
            self.call(method, params, session=True, stage=stage)

        stage = "loading the page"
        navigation = self.call("Page.navigate", {"url": url}, session=True, stage=stage)
        if navigation.get("errorText"):
            raise self.error(stage, f"navigation to {url} failed: {navigation['errorText']}")
        while not self._loaded(url):
            if time.monotonic() + POLL_INTERVAL >= self.deadline:
                raise self.error(stage, f"not loaded within the {self.timeout:g} s budget")
            time.sleep(POLL_INTERVAL)

        stage = "drawing the page"
        shown = self.evaluate(_SHOW % json.dumps(float(recording_time)), stage=stage)
        if not shown.get("drawn"):
            raise self.error(stage, f"the scene was still waiting to be redrawn: {shown}")

        stage = "taking the screenshot"
        # The tab in front and a screencast running, so that the browser draws the page for the
        # capture (see the module docstring); the screencast's own frames are not used.
        self.call("Page.bringToFront", session=True, stage=stage)
        self.call("Page.startScreencast", _SCREENCAST, session=True, stage=stage)
        shot = self.call("Page.captureScreenshot", {"format": "png"}, session=True, stage=stage)
        self.call("Page.stopScreencast", session=True, stage=stage)
        png.write_bytes(base64.b64decode(shot["data"]))

        stage = "closing the browser"
        self.deadline = max(self.deadline, time.monotonic() + CLOSE_GRACE)
        with contextlib.suppress(_Exited):
            self.call("Browser.close", stage=stage)
        try:
            self.process.wait(timeout=max(0.0, self.deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            raise self.error(stage, "chromium did not exit after Browser.close") from None

    def _loaded(self, url: str) -> bool:
        state = self.page_state = self.evaluate(_STATE, stage="loading the page")
        return (
            state.get("url") == url
            and state.get("readyState") == "complete"
            and state.get("pending") == 0
        )

    # -- the protocol -------------------------------------------------------------------------

    def evaluate(self, expression: str, *, stage: str):
        """The value of a JavaScript expression in the page (a promise is awaited)."""
        params = {"expression": expression, "awaitPromise": True, "returnByValue": True}
        answer = self.call("Runtime.evaluate", params, session=True, stage=stage)
        if "exceptionDetails" in answer:
            raise self.error(stage, f"script failed: {_describe(answer['exceptionDetails'])}")
        return answer["result"].get("value")

    def call(self, method: str, params: dict | None = None, *, session=False, stage: str):
        """Sends one DevTools command and returns its result; events that arrive meanwhile are
        noted (exceptions) or raise (a crashed or detached page)."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = self.session
        data = json.dumps(message).encode() + b"\0"
        try:
            while data:
                data = data[os.write(self._write_fd, data) :]
        except BrokenPipeError:
            raise self.error(stage, f"chromium exited before {method}") from None
        while True:
            try:
                answer = self._receive()
            except _Exited:
                if method == "Browser.close":
                    raise
                raise self.error(stage, f"chromium exited while waiting for {method}") from None
            if answer is None:
                raise self.error(
                    stage, f"no answer to {method} within the {self.timeout:g} s budget"
                )
            if answer.get("id") == self._next_id:
                if "error" in answer:
                    raise self.error(stage, f"{method} failed: {answer['error'].get('message')}")
                return answer.get("result", {})
            self._event(answer, stage)

    def _event(self, event: dict, stage: str) -> None:
        method = event.get("method")
        if method == "Runtime.exceptionThrown":
            self.exceptions.append(_describe(event["params"]["exceptionDetails"]))
        elif method in ("Inspector.targetCrashed", "Target.targetCrashed"):
            raise self.error(stage, "the page crashed")
        elif method == "Inspector.detached":
            raise self.error(stage, f"the page detached ({event['params'].get('reason')})")

    def _receive(self) -> dict | None:
        """The next message from Chromium, None at the deadline; _Exited if Chromium is gone."""
        while True:
            end = self._buffer.find(b"\0")
            if end >= 0:
                message = json.loads(self._buffer[:end])
                del self._buffer[: end + 1]
                return message
            remaining = self.deadline - time.monotonic()
            if remaining <= 0:
                return None
            readable, _, _ = select.select([self._read_fd], [], [], min(remaining, 1.0))
            if readable:
                chunk = os.read(self._read_fd, 1 << 20)
                if not chunk:
                    raise _Exited
                self._buffer += chunk
            elif self.process.poll() is not None:
                raise _Exited

    def error(self, stage: str, why: str) -> ChromiumError:
        elapsed = time.monotonic() - self.started
        parts = [f"chromium, {stage}: {why} ({elapsed:.1f} s after start)"]
        if self.page_state is not None:
            parts.append(f"page state {self.page_state}")
        if self.exceptions:
            parts.append("page exceptions: " + " | ".join(self.exceptions[-3:]))
        code = self.process.poll()
        if code is not None:
            parts.append(f"exit code {code}")
        tail = _stderr_tail(self.stderr_path)
        if tail:
            parts.append(f"stderr: {tail}")
        return ChromiumError("; ".join(parts))


class _Exited(Exception):
    """Chromium closed its end of the DevTools pipe."""


def _high_fd(fd: int) -> int:
    """``fd`` moved to a number >= 10 (clear of the 3 and 4 it is redirected to)."""
    high = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return high


def _describe(details: dict) -> str:
    exception = details.get("exception") or {}
    text = exception.get("description") or details.get("text") or "?"
    return text.strip().splitlines()[0]


def _stderr_tail(path: Path, lines: int = 3) -> str:
    """The last lines of Chromium's stderr, without its harmless D-Bus complaints."""
    with contextlib.suppress(OSError):
        text = path.read_text(errors="replace").splitlines()
        useful = [line for line in text if line.strip() and "dbus" not in line.lower()]
        return " | ".join(useful[-lines:])
    return ""
