"""Self-contained HTML reports (imuflow.report): what the page holds, that it needs nothing from
outside, and that a real headless browser (Debian's chromium) loads it and draws its figures."""

from __future__ import annotations

import base64
import io
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import imuflow
from imuflow import report, simulate
from imuflow.evaluate import evaluate
from imuflow.recording import Recording

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    pytest.skip(f"no headless browser installed (looked for {', '.join(BROWSERS)}; apt-get install chromium)")


def run_browser(page: Path, tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    cmd = [
        browser(),
        "--headless",
        "--disable-gpu",
        "--no-sandbox",
        "--no-first-run",
        "--hide-scrollbars",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--enable-logging=stderr",
        "--v=0",
        *args,
        page.resolve().as_uri(),
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)


def embedded_pngs(text: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)]


def assert_self_contained(text: str) -> None:
    assert text.startswith("<!DOCTYPE html>")
    assert "<script" not in text.lower()
    # no external asset: every src/href is inline data (or an in-page anchor)
    for ref in re.findall(r'(?:src|href)="([^"]*)"', text):
        assert ref.startswith(("data:", "#")), ref
    assert "http://" not in text and "https://" not in text


def png_pixels(data: bytes) -> np.ndarray:
    import matplotlib.image as mpimg

    return np.asarray(mpimg.imread(io.BytesIO(data), format="png"))


@pytest.fixture(scope="module")
def sim() -> Recording:
    return simulate.simulate(simulate.random_motion(10.0, 100.0, seed=4), seed=4, name="walk & <turn>")


def test_run_report_without_figures_holds_the_tables(tmp_path: Path, sim) -> None:
    f = imuflow.ComplementaryFilter(tau_acc=2.0)
    res = f.run(sim)
    page = report.run_report(sim, res, tmp_path / "r", filter=f, figures=False)
    text = page.read_text(encoding="utf-8")
    assert_self_contained(text)
    assert page == tmp_path / "r" / "report.html"
    assert "walk &amp; &lt;turn&gt;" in text  # names are escaped
    assert "<td>tau_acc</td>" in text and '<td class="num">2</td>' in text
    e = imuflow.metrics.broad_errors(res.quat, sim.quat)
    assert f'<td class="num">{e.total:.4g}</td>' in text
    assert "Figures were not asked for." in text
    assert embedded_pngs(text) == []


def test_run_report_embeds_figures(tmp_path: Path, sim) -> None:
    pytest.importorskip("matplotlib")
    f = imuflow.Madgwick()
    page = report.run_report(sim, f.run(sim), tmp_path, filter=f)
    text = page.read_text(encoding="utf-8")
    assert_self_contained(text)
    pngs = embedded_pngs(text)
    assert len(pngs) == 3  # signals and diagnostics, orientation, error against the reference
    sizes = [png_pixels(data).shape[:2] for data in pngs]
    assert sizes[0] == (750, 900)  # signals: three panels, figsize (9, 7.5) at 100 dpi
    for data in pngs[1:]:
        px = png_pixels(data)
        assert px.shape[:2] == (650, 900)  # figsize (9, 6.5) at 100 dpi
        assert len(np.unique(px[..., :3].reshape(-1, 3), axis=0)) > 20


def test_run_report_checks_lengths(tmp_path: Path, sim) -> None:
    res = imuflow.GyroIntegrator().run(sim.gyr[:50], sim.acc[:50], rate=100.0)
    with pytest.raises(imuflow.errors.ImuflowError, match="rows"):
        report.run_report(sim, res, tmp_path)


def test_evaluation_html(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    recs = [
        simulate.simulate(simulate.random_motion(5.0, 50.0, seed=s), seed=s, name=f"t{s}") for s in (1, 2)
    ]
    res = evaluate({"complementary": ("complementary", {"tau_acc": [0.5, 2.0, 8.0]})}, recs, workers=1)
    page = report.evaluation_html(res, tmp_path)
    text = page.read_text(encoding="utf-8")
    assert_self_contained(text)
    assert len(embedded_pngs(text)) == 2  # bar chart, error versus tau_acc
    best = res.best()["complementary"]
    assert f'<td class="num">{best.value:.4g}</td>' in text


def test_html_page_rejects_unknown_content() -> None:
    with pytest.raises(imuflow.errors.ImuflowError, match="Cannot put a dict"):
        report.html_page("x", [report.Section("s", [{"a": 1}])])


def test_the_page_renders_in_a_headless_browser(tmp_path: Path, sim) -> None:
    pytest.importorskip("matplotlib")
    f = imuflow.ComplementaryFilter()
    page = report.run_report(sim, f.run(sim), tmp_path / "r", filter=f)
    dom = run_browser(page, tmp_path, "--dump-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert dom.stdout.count("<img") == 3 and "<h2>Orientation</h2>" in dom.stdout
    assert "<h2>Signals and diagnostics</h2>" in dom.stdout
    shot = tmp_path / "shot.png"
    out = run_browser(page, tmp_path, f"--screenshot={shot}", "--window-size=1200,3600")
    assert out.returncode == 0 and shot.is_file(), out.stderr[-2000:]
    px = png_pixels(shot.read_bytes())[..., :3]
    assert px.shape[:2] == (3600, 1200)
    # figures drew: coloured (not grey) pixels, which text and tables alone do not have
    rgb = np.round(px * 255).astype(int)
    coloured = (rgb.max(axis=2) - rgb.min(axis=2)) > 60
    assert coloured.mean() > 0.002, f"{coloured.mean():.4%} coloured pixels"
    log = dom.stderr + out.stderr
    bad = [
        ln
        for ln in log.splitlines()
        if "CONSOLE" in ln or "Failed to load resource" in ln or "Uncaught" in ln
    ]
    assert bad == []
