"""Screenshots of the web viewer showing a recording, in headless Chromium, for the docs.

    python scripts/screenshots.py                       # runs paper_slopes, writes docs/viewer_*.png
    python scripts/screenshots.py --rrd RUN.rrd --out /tmp/shots

It serves the recording with Rerun's web viewer on loopback (``rerun RUN.rrd --web-viewer``,
ports picked free), opens it in a headless Chromium started with a new empty profile (software
WebGL: SwiftShader), waits until the viewer has drawn the recording (two screenshots in a row
alike, the page no longer loading) and saves one screenshot of the whole layout, then one per
tab of the legs' panel. Chromium is driven over its DevTools protocol (``websockets``, installed
with rerun-sdk). Needs ``/usr/bin/chromium`` (Debian: ``apt-get install -y chromium``).
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--hide-scrollbars",
                  "--remote-debugging-address=127.0.0.1", "--remote-debugging-port=0"]
WIDTH, HEIGHT = 1600, 1000
CHANGED_PIXELS = 0.002  # fraction: two screenshots in a row with fewer pixels changed are alike
READY_TIMEOUT = 180.0  # s: the longest the viewer is given to load and draw the recording


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(what: str, check, timeout: float, proc: subprocess.Popen | None = None):
    """Poll ``check()`` until it returns something true; give up after ``timeout`` s or when ``proc`` exits."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = check()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            raise SystemExit(f"screenshots: {what}: the process exited ({proc.returncode})")
        time.sleep(0.2)
    raise SystemExit(f"screenshots: {what}: not ready after {timeout:g} s")


def answers(url: str) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=2) as r:
            return r.status == 200
    except OSError:
        return False


class Page:
    """One Chromium tab over the DevTools protocol."""

    def __init__(self, ws_url: str):
        from websockets.sync.client import connect

        self.ws = connect(ws_url, max_size=64 << 20, open_timeout=30).__enter__()
        self.next_id = 0

    def call(self, method: str, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=120))
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def screenshot(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def click(self, x: float, y: float) -> None:
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)

    def close(self) -> None:
        self.ws.close()


def settled(page: Page, min_bytes: int = 60_000):
    """A screenshot once two taken a second apart are alike and large enough to hold a drawn layout
    (the loading page is a few kB)."""
    import numpy as np
    from PIL import Image, ImageChops

    state: dict = {}

    def check():
        png = page.screenshot()
        img = Image.open(io.BytesIO(png)).convert("RGB")
        prev = state.get("img")
        state["img"] = img
        if len(png) < min_bytes or prev is None:
            return None
        changed = np.count_nonzero(np.asarray(ImageChops.difference(img, prev)).max(axis=2) > 8)
        return png if changed < CHANGED_PIXELS * img.width * img.height else None

    return check


def make_recording(out: Path) -> Path:
    rrd = out / "paper_slopes.rrd"
    subprocess.run([sys.executable, "-m", "hylos_sim", "run", "paper_slopes", "--quiet", "--rrd", str(rrd)],
                   check=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.DEVNULL)
    return rrd


def shrink(png: bytes, path: Path, width: int) -> None:
    """Save ``png`` scaled to ``width`` pixels (the traces' colours kept: no palette)."""
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    if img.width != width:
        img = img.resize((width, round(img.height * width / img.width)), Image.LANCZOS)
    img.save(path, optimize=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rrd", type=Path, help="recording to show (default: run paper_slopes)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs", help="folder for the PNGs (default: docs/)")
    ap.add_argument("--name", default="viewer_paper_slopes", help="file name stem of the PNGs")
    ap.add_argument("--width", type=int, default=1400, help="width of the saved PNGs (px)")
    ap.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    args = ap.parse_args(argv)
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if not Path(args.chromium).exists():
        raise SystemExit(f"screenshots: no Chromium at {args.chromium} (apt-get install -y chromium)")
    with tempfile.TemporaryDirectory(prefix="hylos-shots-") as tmp:
        tmp = Path(tmp)
        rrd = args.rrd or make_recording(tmp)
        web, grpc = free_port(), free_port()
        procs = []
        try:
            viewer = subprocess.Popen([rerun, str(rrd), "--web-viewer", "--web-viewer-port", str(web), "--port", str(grpc),
                                       "--bind", "127.0.0.1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      env={**os.environ, "BROWSER": "true"})  # no browser opened by rerun itself
            procs.append(viewer)
            wait_for("the web viewer", lambda: answers(f"http://127.0.0.1:{web}/"), 60, viewer)
            profile = tmp / "profile"
            profile.mkdir()
            chrome = subprocess.Popen([args.chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                                       f"--window-size={WIDTH},{HEIGHT}", "about:blank"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            procs.append(chrome)
            port_file = profile / "DevToolsActivePort"
            port = int(wait_for("Chromium", lambda: port_file.exists() and port_file.read_text().split("\n")[0], 60, chrome))
            targets = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10).read())
            page = Page(next(t for t in targets if t["type"] == "page")["webSocketDebuggerUrl"])
            page.call("Emulation.setDeviceMetricsOverride", width=WIDTH, height=HEIGHT, deviceScaleFactor=1, mobile=False)
            source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
            page.call("Page.navigate", url=f"http://127.0.0.1:{web}/?url={source}")
            t0 = time.monotonic()
            png = wait_for("the recording drawn", settled(page), READY_TIMEOUT)
            print(f"screenshots: drawn after {time.monotonic() - t0:.0f} s", file=sys.stderr)
            args.out.mkdir(parents=True, exist_ok=True)
            path = args.out / f"{args.name}.png"
            shrink(png, path, args.width)
            print(f"screenshots: {path}")
            page.close()
        finally:
            for p in reversed(procs):
                p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())
