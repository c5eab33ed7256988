"""Make the README's screenshot of the Rerun view (``docs/view.png``); not part of ``make test``.

Run it as ``tools/screenshot_view.sh`` (which first installs what it needs) or directly::

    .venv/bin/python -m datas.view.screenshot --out docs/view.png

It takes a picture of the real Rerun viewer (the one shipped with rerun-sdk), shown on a
virtual display and drawn by a software rasterizer, so no screen and no GPU are needed:

1. starts ``Xvfb`` (an X server in memory, ``-nolisten tcp``) on a free display;
2. starts the viewer with the command line ``datas view`` spawns it with
   (:func:`datas.view.target.viewer_command`: gRPC on 127.0.0.1 only, a free port), plus
   ``--window-size`` and ``--renderer vulkan`` (Mesa's lavapipe without a GPU);
3. sends it the flight as ``datas view FLIGHT --connect URL`` does
   (:func:`datas.view.flight.view_flight`: the recording and its default blueprint);
4. drives it with ``rerun.experimental.ViewerClient``: waits until the recording is in,
   puts the time cursor 93 % of the way through the flight (the middle of the last
   segment, for the fixture flight), paused, lets the start-up notifications fade and
   takes a screenshot of the whole window;
5. crops off the viewer's top bar (menu and search; without a GPU it carries "Software
   rasterizer" and "Docker" warning badges), checks that the image is not blank, scales
   it to the window's size in points, quantises it to a 256-colour PNG (the viewer's UI
   is a few flat colours) and writes it; stops the viewer and the X server.

With ``--headless`` (or without ``Xvfb``) the viewer's own offscreen mode
(``rerun --headless``) is used instead of steps 1-2; its tables lay out their columns
narrower than a windowed viewer's.

The viewer's settings and stored blueprints live in a temporary folder (``HOME`` and the
``XDG_*`` folders point there): none of the user's is read or left behind.

Needs: rerun-sdk (``datas[view]``), Pillow (a dependency of matplotlib), a Vulkan driver
and Xvfb: on Debian ``apt-get install mesa-vulkan-drivers libvulkan1 xvfb``.
"""

from __future__ import annotations

import argparse
import io
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from datas.view.options import LOCALHOST, ViewTarget

__all__ = ["screenshot"]

FIXTURE = Path(__file__).resolve().parents[2] / "fixtures" / "flight9-demo.mcap"
#: How long the X server and the viewer may take to start, and the data to arrive (s).
START_TIMEOUT_S = 60.0
LOAD_TIMEOUT_S = 120.0
#: The viewer's start-up notifications fade after a few seconds.
SETTLE_S = 10.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((LOCALHOST, 0))
        return int(s.getsockname()[1])


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _xvfb(stack: ExitStack, size: str, log: Any) -> str:
    """Start Xvfb on a free display (it picks one and writes its number); its name.

    The screen is more than twice the window's size: the window opens in its top-left
    corner, the pointer rests in the screen's middle, off the window (nothing hovered).
    """
    w, h = (int(v) for v in size.lower().split("x"))
    r, wfd = os.pipe()
    screen = f"{2 * w + 200}x{2 * h + 200}x24"
    cmd = ["Xvfb", "-displayfd", str(wfd), "-screen", "0", screen, "-nolisten", "tcp"]
    proc = subprocess.Popen(cmd, pass_fds=(wfd,), stdin=subprocess.DEVNULL, stdout=log, stderr=log)
    os.close(wfd)
    stack.callback(_stop, proc)
    with os.fdopen(r) as f:
        number = f.readline().strip()  # written once the server is ready
    if not number:
        raise RuntimeError(f"Xvfb did not start (status {proc.poll()})")
    return f":{number}"


def _client(url: str, proc: subprocess.Popen, deadline: float) -> Any:
    from rerun.experimental import ViewerClient

    while True:
        if proc.poll() is not None:
            raise RuntimeError(f"the viewer exited (status {proc.returncode})")
        try:
            client = ViewerClient.connect(url)
            client.get_state()
            return client
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


def _wait_loaded(client: Any, deadline: float) -> Any:
    """The viewer's recording once its gpst timeline has stopped growing."""
    last = None
    while True:
        state = client.get_state()
        rec = state.recordings[0] if state.recordings else None
        gpst = None if rec is None else next((t for t in rec.timelines if t.name == "gpst"), None)
        now = None if gpst is None else (gpst.start, gpst.end)
        if not state.loading and now is not None and now == last:
            return rec
        last = now
        if time.monotonic() > deadline:
            raise RuntimeError("the viewer did not receive the recording in time")
        time.sleep(1.0)


def _top_bar_height(img: Any) -> int:
    """Rows of the viewer's top bar (down to its separator line), 0 if none is found."""
    w, h = img.size
    grey = img.convert("L")
    for y in range(10, min(160, h)):
        lo, hi = grey.crop((2, y, w - 2, y + 1)).getextrema()  # not the window's border
        above = grey.getpixel((w // 2, y - 1))
        if hi - lo <= 2 and lo > above + 20:  # one flat line, lighter than the bar
            return y + 1
    return 0


def _check_and_pack(
    png: bytes, out: Path, width: int, colours: int, crop_top_bar: bool
) -> tuple[int, int]:
    from PIL import Image, ImageStat

    img = Image.open(io.BytesIO(png)).convert("RGB")
    if crop_top_bar:
        img = img.crop((0, _top_bar_height(img), img.width, img.height))
    if max(ImageStat.Stat(img).stddev) < 5.0:  # one flat colour: black, grey
        raise RuntimeError("the screenshot is blank: the viewer rendered nothing")
    if img.width > width:  # a viewer drawn at more than one pixel per point
        img = img.resize((width, round(img.height * width / img.width)), Image.Resampling.LANCZOS)
    packed = img.quantize(colors=colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out.parent.mkdir(parents=True, exist_ok=True)
    packed.save(out, optimize=True)
    return img.size


def screenshot(
    out: Path,
    flight: Path = FIXTURE,
    *,
    size: str = "1600x1040",
    at: float = 0.93,
    colours: int = 256,
    top_bar: bool = False,
    headless: bool | None = None,
) -> tuple[int, int]:
    """Write a screenshot of the Rerun view of ``flight`` to ``out`` (PNG).

    Parameters
    ----------
    out : Path
    flight : Path
        The flight file shown (the bundled fixture flight by default).
    size : str
        The viewer's window, ``WIDTHxHEIGHT`` in points (the image's width in pixels).
    at : float
        Where the time cursor stands, as a fraction of the flight's span.
    colours : int
        Size of the PNG's palette.
    top_bar : bool
        Keep the viewer's top bar (cropped off by default: on a machine without a GPU it
        carries warning badges about the software rasterizer).
    headless : bool, optional
        ``rerun --headless`` instead of a window on Xvfb; by default only without Xvfb.

    Returns
    -------
    (int, int)
        The image's width and height in pixels.
    """
    from datas.view.flight import view_flight
    from datas.view.target import viewer_command

    width = int(size.lower().split("x")[0])
    if headless is None:
        headless = shutil.which("Xvfb") is None
    with tempfile.TemporaryDirectory(prefix="datas-shot-") as tmp, ExitStack() as stack:
        log = stack.enter_context(open(Path(tmp) / "viewer.log", "wb"))  # noqa: SIM115
        env = {
            **os.environ,
            "HOME": tmp,
            "XDG_CONFIG_HOME": f"{tmp}/config",
            "XDG_DATA_HOME": f"{tmp}/data",
            "XDG_CACHE_HOME": f"{tmp}/cache",
            "XDG_RUNTIME_DIR": tmp,
        }
        env.pop("WAYLAND_DISPLAY", None)
        env.pop("DISPLAY", None)
        if not headless:
            env["DISPLAY"] = _xvfb(stack, size, log)
        target = ViewTarget(port=_free_port())  # what `datas view` spawns: on 127.0.0.1
        cmd = viewer_command(target) + ["--window-size", size, "--renderer", "vulkan"]
        if headless:
            cmd.append("--headless")
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env)
        stack.callback(_stop, proc)
        try:
            url = f"rerun+http://{target.bind}:{target.port}/proxy"
            client = _client(url, proc, time.monotonic() + START_TIMEOUT_S)
            view_flight(flight, ViewTarget(connect=url))  # as `datas view FLIGHT --connect URL`
            rec = _wait_loaded(client, time.monotonic() + LOAD_TIMEOUT_S)
            gpst = next(t for t in rec.timelines if t.name == "gpst")
            cursor = int(gpst.start + at * (gpst.end - gpst.start))
            client.set_time(
                "gpst", timestamp=cursor * 1e-9, play_state="paused", recording=rec.store_id
            )
            for _ in range(int(SETTLE_S)):  # a headless viewer paints only when asked
                client.take_screenshot(max_size=64)
                time.sleep(1.0)
            png = client.take_screenshot()
            return _check_and_pack(png, out, width, colours, crop_top_bar=not top_bar)
        except BaseException:
            log.flush()
            tail = (Path(tmp) / "viewer.log").read_bytes()[-3000:].decode(errors="replace")
            print(f"viewer log (end):\n{tail}", file=sys.stderr)
            raise


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m datas.view.screenshot",
        description="Screenshot the Rerun view of a flight (the README's docs/view.png).",
    )
    p.add_argument("--out", type=Path, default=Path("docs/view.png"), help="the PNG to write")
    p.add_argument("--flight", type=Path, default=FIXTURE, help="the flight file shown")
    p.add_argument("--size", default="1600x1040", help="window in points (default 1600x1040)")
    p.add_argument(
        "--at", type=float, default=0.93, help="time cursor, fraction of the span (default 0.93)"
    )
    p.add_argument("--colours", type=int, default=256, help="PNG palette size (default 256)")
    p.add_argument("--top-bar", action="store_true", help="keep the viewer's top bar")
    p.add_argument(
        "--headless", action="store_true", help="rerun --headless instead of a window on Xvfb"
    )
    args = p.parse_args(argv)
    w, h = screenshot(
        args.out,
        args.flight,
        size=args.size,
        at=args.at,
        colours=args.colours,
        top_bar=args.top_bar,
        headless=True if args.headless else None,
    )
    print(f"wrote {args.out}: {w}x{h} px, {args.out.stat().st_size / 1024:.0f} KiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
