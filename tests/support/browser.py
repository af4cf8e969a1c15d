"""Open an HTML file in headless Chromium (Debian's ``chromium``) and report what a reader would see.

No driver library: Chromium itself loads the page once, then dumps the DOM and takes a screenshot
(one launch: each costs about a second of both cores). A probe script, put first in a copy of the
page, records errors (uncaught exceptions, resources that fail to load, ``console.error``) and, on
load, every image's ``complete``/``naturalWidth``/``naturalHeight``, into a hidden element of the
dumped DOM (hidden, so the screenshot is the page's own).
Chromium logs every console message of the page to stderr (``--enable-logging=stderr``) as
``CONSOLE`` lines; those are collected too (the report has no script, so it should log nothing).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

PROBE = """<script>
window.__kickctl_errors = [];
(function () {
  var original = console.error;
  console.error = function () {
    window.__kickctl_errors.push("console.error: " + Array.prototype.join.call(arguments, " "));
    return original.apply(console, arguments);
  };
  window.addEventListener("error", function (e) {
    var t = e.target;
    window.__kickctl_errors.push(e.message ? "error: " + e.message
      : "failed to load: " + ((t && (t.currentSrc || t.src || t.href)) || "?").slice(0, 80));
  }, true);
  window.addEventListener("load", function () {
    var images = Array.prototype.map.call(document.images, function (i) {
      return {src: i.src.slice(0, 40), complete: i.complete, width: i.naturalWidth, height: i.naturalHeight};
    });
    var out = document.createElement("pre");
    out.id = "kickctl-probe";
    out.style.display = "none";
    out.textContent = JSON.stringify({errors: window.__kickctl_errors, images: images});
    document.body.appendChild(out);
  });
})();
</script>"""

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--no-first-run",
         "--disable-extensions", "--enable-logging=stderr", "--v=0", "--virtual-time-budget=15000"]


def chromium() -> str | None:
    """The Chromium binary, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _run(binary: str, args: list[str], profile: str, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([binary, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "HOME": profile})


def open_page(html_file: Path | str, *, width: int = 1280, height: int = 2400, timeout: float = 90.0) -> dict:
    """Load ``html_file`` in headless Chromium.

    Returns ``{"errors": [...], "console": [...], "images": [{src, complete, width, height}],
    "screenshot": Path}``; raises RuntimeError if Chromium does not produce them.
    """
    binary = chromium()
    if binary is None:
        raise RuntimeError("no chromium on PATH")
    html_file = Path(html_file)
    work = Path(tempfile.mkdtemp(prefix="kickctl-browser-"))
    try:
        text = html_file.read_text(encoding="utf-8")
        probed = re.sub(r"<head>", "<head>" + PROBE, text, count=1)
        assert probed != text, "no <head> in the page"
        page = html_file.with_name(f".probe-{os.getpid()}-{html_file.name}")
        page.write_text(probed, encoding="utf-8")  # beside the original: same folder, same relative links
        shot = work / "screenshot.png"
        try:
            res = _run(binary, ["--dump-dom", f"--screenshot={shot}", f"--window-size={width},{height}",
                                page.resolve().as_uri()], str(work / "profile"), timeout)
        finally:
            page.unlink()
        m = re.search(r'<pre id="kickctl-probe"[^>]*>(.*?)</pre>', res.stdout, re.S)
        if not m:
            raise RuntimeError(f"chromium dumped no probe (exit {res.returncode}): {res.stderr[-2000:]}")
        if not shot.is_file():
            raise RuntimeError(f"chromium wrote no screenshot (exit {res.returncode}): {res.stderr[-2000:]}")
        import html as _html

        probe = json.loads(_html.unescape(m.group(1)))
        console = [line for line in res.stderr.splitlines() if ":CONSOLE" in line]
        kept = Path(tempfile.mkdtemp(prefix="kickctl-shot-")) / "screenshot.png"
        shutil.copy(shot, kept)
        return {"errors": probe["errors"], "console": console, "images": probe["images"], "screenshot": kept}
    finally:
        shutil.rmtree(work, ignore_errors=True)


def blankness(png: Path) -> dict:
    """How much of a screenshot is not background: the share of pixels that differ from the most
    common colour, and the number of distinct colours."""
    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(png).convert("RGB")).reshape(-1, 3).astype(np.uint32)
    # one integer per colour: np.unique(axis=0) on the rows sorts them lexicographically, 25 times slower
    _, counts = np.unique(a[:, 0] << 16 | a[:, 1] << 8 | a[:, 2], return_counts=True)
    return {"ink": float(1 - counts.max() / counts.sum()), "colours": int(len(counts))}
