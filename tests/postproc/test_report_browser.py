"""The analysis report opens offline in a real browser (headless Debian Chromium via Playwright).

Skips, saying why, where no Chromium is installed (`make test` installs Debian's package where
it can) or Playwright is missing.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from datas.postproc import analyze
from datas.postproc.report import write_report
from tests.postproc.synthetic import Synthetic, write

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="no chromium on this machine (Debian package "
    "chromium; `make test` installs it where it is root on Debian)",
)
def test_report_renders_offline_with_every_table_and_plot(tmp_path: Path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    path = tmp_path / "f.mcap"
    write(path, Synthetic(y_amp_m=1.0, gust_sigma=0.4, duration_s=200.0))
    files = write_report(analyze(path), tmp_path / "report")
    html = files["html"]
    n_plots = sum(1 for k in files if k not in ("html", "md", "json"))
    requests: list[str] = []
    errors: list[str] = []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page()
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))

        def route(r):
            url = r.request.url
            if url.startswith(("file://", "data:")):
                r.continue_()
            else:
                requests.append(url)
                r.abort()

        page.route("**/*", route)
        page.goto(html.as_uri())
        page.wait_for_load_state("load")
        tables = page.eval_on_selector_all("table", "ts => ts.map(t => t.rows.length)")
        images = page.eval_on_selector_all(
            "img", "is => is.map(i => [i.complete, i.naturalWidth, i.naturalHeight])"
        )
        title = page.title()
        browser.close()
    assert title == "Analysis of synthetic"
    assert tables == [2, 4]  # wind: header + 1 flight; segments: header + 3
    assert len(images) == n_plots >= 6
    assert all(ok and w > 100 and h > 100 for ok, w, h in images), images
    assert errors == []
    assert requests == []
