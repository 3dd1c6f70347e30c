"""Pictures of a ``viewer.html`` taken in a real browser: a PNG screenshot and an animated GIF.

Drives Debian's (or any) Chromium through Playwright for Python (the optional extra
``armplan[viewer]``; Playwright's own browser download is not needed): the page is opened from
its file, set to a time with its slider code, and the 3-D canvas is captured. Frames of a GIF
are quantized to a shared 128-colour palette with Pillow.
"""

from __future__ import annotations

import io
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from armplan.errors import InputError
import tempfile

BROWSER_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update",
                "--disable-sync"]
"""Chromium flags: root needs --no-sandbox; without the background-networking ones a closed
network refuses Chromium's own connections at every start. WebGL still works (software)."""


def find_chromium() -> str | None:
    """Path of a Chromium binary: $ARMPLAN_CHROMIUM, else chromium / chromium-browser /
    google-chrome on PATH; None when there is none."""
    env = os.environ.get("ARMPLAN_CHROMIUM")
    if env:
        return env if Path(env).exists() else None
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        p = shutil.which(name)
        if p:
            return p
    return None


@contextmanager
def browser_page(width: int = 960, height: int = 600) -> Iterator[object]:
    """A Playwright page in headless Chromium, closed on exit; InputError when Playwright or a
    browser is missing."""
    try:
        from playwright.sync_api import sync_playwright  # optional: playwright (the [viewer] extra)
    except ImportError:
        raise InputError("pictures of the viewer need Playwright for Python: "
                         "pip install 'armplan[viewer]'") from None
    exe = find_chromium()
    if exe is None:
        raise InputError("no Chromium found (install it, e.g. apt-get install chromium, or set "
                         "ARMPLAN_CHROMIUM to its path)")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=BROWSER_ARGS)
        try:
            page = browser.new_page(viewport={"width": width, "height": height})
            yield page
        finally:
            browser.close()


def open_viewer(page, html: str | Path, timeout_ms: float = 20000) -> None:
    """Load a viewer file into ``page`` and wait until it has drawn its first frame."""
    page.goto(Path(html).resolve().as_uri())
    page.wait_for_function("window.armplanViewer && window.armplanViewer.ready",
                           timeout=timeout_ms)


def capture(html: str | Path, png: str | Path | None = None, gif: str | Path | None = None,
            *, time_s: float | None = None, frames: int = 40, fps: float = 12.5,
            view: str = "iso", width: int = 1200, height: int = 700,
            gif_size: tuple[int, int] = (640, 440)) -> list[Path]:
    """Pictures of one viewer page, in one browser session: ``png`` a screenshot of the whole
    page (``width`` x ``height`` px) at ``time_s`` (s; default the middle of the motion);
    ``gif`` an animated GIF of the 3-D canvas (``gif_size`` px), ``frames`` evenly spaced times
    over the motion shown at ``fps`` (its own pace, not the motion's). Returns the paths."""
    if gif is not None and frames < 2:
        raise InputError(f"a GIF needs at least 2 frames, got {frames}", path="--frames")
    made = []
    with browser_page(width, height) as page:
        open_viewer(page, html)
        page.evaluate("v => window.armplanViewer.view(v)", view)
        t0, t1 = page.evaluate("window.armplanViewer.timeRange()")
        if png is not None:
            page.evaluate("s => window.armplanViewer.setTime(s)",
                          (t0 + t1) / 2 if time_s is None else float(time_s))
            _write_bytes(png, page.screenshot(type="png"))
            made.append(Path(png))
        if gif is not None:
            # the canvas at gif_size, the side panel and the control bar beside it
            w, h = gif_size
            for _ in range(2):  # the panel and the bar take what they need: measure, correct
                page.set_viewport_size({"width": w, "height": h})
                box = page.locator("#view").bounding_box()
                w += gif_size[0] - round(box["width"])
                h += gif_size[1] - round(box["height"])
            page.evaluate("window.armplanViewer.draw()")
            shots = []
            for k in range(frames):
                page.evaluate("s => window.armplanViewer.setTime(s)",
                              t0 + (t1 - t0) * k / (frames - 1))
                shots.append(page.locator("#view").screenshot(type="png"))
            _write_bytes(gif, _gif(shots, fps))
            made.append(Path(gif))
    return made


def _write_bytes(path: str | Path, data: bytes) -> None:
    """Write a picture atomically: a temporary file beside it, then a rename."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)  # an ordinary new file's mode, not mkstemp's 0600
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _gif(pngs: list[bytes], fps: float) -> bytes:
    """An animated GIF of PNG frames, quantized to one shared 128-colour palette (Pillow)."""
    from PIL import Image  # optional and heavy: Pillow, for --gif only

    images = [Image.open(io.BytesIO(b)).convert("RGB") for b in pngs]
    pal = images[len(images) // 2].quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    q = [im.quantize(palette=pal, dither=Image.Dither.NONE) for im in images]
    buf = io.BytesIO()
    q[0].save(buf, format="GIF", save_all=True, append_images=q[1:],
              duration=round(1000 / fps), loop=0, optimize=True)
    return buf.getvalue()
