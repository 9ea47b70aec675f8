"""Reports: an evaluation's group-mean tables (markdown, CSV) and figures, and self-contained
HTML pages of an evaluation (:func:`evaluation_html`) and of one run (:func:`run_report`).

Follows the presentation of D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD — A Benchmark
for Robust Inertial Orientation Estimation", *Data* 6(7):72, 2021 (CC-BY-4.0): per group, the
mean of the per-trial RMSEs (degrees) at each filter's best single setting for all trials, a bar
chart per group and the error-versus-parameter curve. Figures need ``matplotlib`` (optional).

A presentation layer over :class:`imuflow.evaluate.Results` and the other result objects: it
reads results and never runs an estimator or an evaluation; figures come from :mod:`imuflow.plot`.
Only the command line (:mod:`imuflow.cli`) and the demo (:mod:`imuflow.demo`) import it.

HTML pages (:func:`html_page`, :func:`write_html`) are one file each: tables, text and figures
embedded as base64 PNG, no external asset and no script.
"""

from __future__ import annotations

import base64
import csv
import datetime
import html
import io
import os
import platform
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from imuflow.errors import ImuflowError
from imuflow.evaluate.errors import EvaluationError
from imuflow.evaluate.peers import PEERS
from imuflow.evaluate.results import Results, group_table

__all__ = [
    "Image",
    "Preformatted",
    "Section",
    "Table",
    "evaluation_html",
    "figure_image",
    "figure_png",
    "group_table",
    "html_page",
    "markdown_report",
    "plot_groups",
    "plot_parameter",
    "run_report",
    "write_html",
    "write_report",
]


def _md(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    cols = list(rows[0])
    rule = "|" + "|".join("---:" if c not in ("group", "filter", "params") else "---" for c in cols) + "|"
    lines = ["| " + " | ".join(cols) + " |", rule]
    for r in rows:
        cells = [f"{v:.2f}" if isinstance(v, float) else str(v) for v in r.values()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _evaluation_tables(
    results: Results, group_order: Sequence[str] | None = None
) -> list[tuple[str, list[dict[str, Any]]]]:
    """The tables of an evaluation report, each with its heading, for markdown and HTML alike."""
    key = "total" if "total" in results.metrics else results.metrics[0]
    top = results.overall or f"all {len(results.trials())} trials"
    best = [
        {"filter": b.filter, "params": _params(b.params), f"mean {key}": b.value}
        for b in results.best(key).values()
    ]
    out = [(f"Best single setting for all trials (lowest mean {key} RMSE over {top})", best)]
    for m in results.metrics:
        out.append((f"{m} RMSE per group, best single setting", group_table(results, m, "best", group_order)))
    if any(len(results.values(f, key)) > 1 for f in results.filters):
        out.append(
            (
                f"{key} RMSE per group, per-trial optimum (lower bound of tuning)",
                group_table(results, key, "per_trial", group_order),
            )
        )
    return out


_METRICS_NOTE = (
    "Metrics of BROAD (Laidig et al., Data 6(7):72, 2021, CC-BY-4.0): total, heading and "
    "inclination error of q_est ⊗ conj(q_ref); per group the mean of the per-trial RMSEs."
)


def markdown_report(results: Results, group_order: Sequence[str] | None = None) -> str:
    """A markdown summary: best settings, group-mean tables per metric, per-trial optima.

    >>> from imuflow.recording import Recording
    >>> from imuflow.evaluate import evaluate
    >>> q = np.tile([1.0, 0, 0, 0], (10, 1))
    >>> rec = Recording(gyr=np.zeros((10, 3)), acc=np.ones((10, 3)), rate=10.0, quat=q, name="t")
    >>> print(markdown_report(evaluate({"perfect": lambda g, a, m, r: q}, [rec], workers=1)).splitlines()[0])
    # Orientation error (RMSE, degrees)
    """
    parts = ["# Orientation error (RMSE, degrees)", "", _METRICS_NOTE.replace("Data 6", "*Data* 6")]
    for heading, rows in _evaluation_tables(results, group_order):
        parts += ["", f"## {heading}", "", _md(rows)]
    parts += ["", f"_{_provenance(results)}_"]
    return "\n".join(parts) + "\n"


def _provenance(results: Results) -> str:
    """Versions and timing, so a table can be reproduced."""
    import platform
    from importlib import metadata

    vers = []
    for pkg in ("imuflow", "numpy", *dict.fromkeys(package for package, _ in PEERS.values())):
        try:
            vers.append(f"{pkg} {metadata.version(pkg)}")
        except metadata.PackageNotFoundError:
            continue
    n_runs = len(results.runs)
    return (
        f"{len(results.trials())} trials, {n_runs} runs in {results.wall_seconds:.1f} s; "
        f"{', '.join(vers)}; Python {platform.python_version()}."
    )


def _params(p: dict[str, Any]) -> str:
    text = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in p.items())
    return text or "(defaults)"


def plot_groups(
    results: Results,
    path: str | os.PathLike[str],
    metric: str = "total",
    group_order: Sequence[str] | None = None,
) -> Path:
    """:func:`imuflow.plot.groups` (mean ``metric`` RMSE per group at each filter's best
    setting) saved to ``path``."""
    from imuflow import plot

    return plot.save(plot.groups(results, metric, group_order), path, dpi=120)


def plot_parameter(
    results: Results, path: str | os.PathLike[str], filter: str, metric: str = "total"
) -> Path | None:
    """:func:`imuflow.plot.parameter` (mean ``metric`` RMSE over all trials versus the one varied
    parameter of ``filter``) saved to ``path``; ``None`` (and no file) unless exactly one
    parameter varies in the grid."""
    from imuflow import plot

    fig = plot.parameter(results, filter, metric)
    return None if fig is None else plot.save(fig, path, dpi=120)


def _has_matplotlib() -> bool:
    import importlib.util

    return importlib.util.find_spec("matplotlib") is not None


def write_report(
    results: Results,
    out_dir: str | os.PathLike[str],
    *,
    figures: bool = True,
    group_order: Sequence[str] | None = None,
) -> list[Path]:
    """Writes ``results.csv`` (tidy), ``group_means.csv``, ``per_trial_best.csv``, ``report.md``
    and, with matplotlib, ``groups.png`` and ``parameter_<filter>.png``; returns the paths.

    >>> import tempfile
    >>> from imuflow.recording import Recording
    >>> from imuflow.evaluate import evaluate
    >>> q = np.tile([1.0, 0, 0, 0], (10, 1))
    >>> rec = Recording(gyr=np.zeros((10, 3)), acc=np.ones((10, 3)), rate=10.0, quat=q, name="t")
    >>> res = evaluate({"perfect": lambda g, a, m, r: q}, [rec], workers=1)
    >>> sorted(p.name for p in write_report(res, tempfile.mkdtemp(), figures=False))
    ['group_means.csv', 'per_trial_best.csv', 'report.md', 'results.csv']
    """
    d = Path(out_dir)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise EvaluationError(f"Could not create the report folder {str(d)!r}: {e.strerror or e}.") from e
    files = []
    results.to_csv(d / "results.csv")
    files.append(d / "results.csv")
    key = "total" if "total" in results.metrics else results.metrics[0]
    for name, rows in (
        ("group_means.csv", results.group_means()),
        ("per_trial_best.csv", results.per_trial_best(key)),
    ):
        _write(d / name, lambda f, rows=rows: _csv(f, rows))
        files.append(d / name)
    _write(d / "report.md", lambda f: f.write(markdown_report(results, group_order)))
    files.append(d / "report.md")
    if figures:
        if not _has_matplotlib():
            return files
        files.append(plot_groups(results, d / "groups.png", key, group_order))
        for name in results.filters:
            safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
            p = plot_parameter(results, d / f"parameter_{safe}.png", name, key)
            if p is not None:
                files.append(p)
    return files


def _csv(f: Any, rows: list[dict[str, Any]]) -> None:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)


def _write(path: Path, fill: Any) -> None:
    """Writes a text file, an unwritable path reported with its name."""
    try:
        with open(path, "w", newline="", encoding="utf-8") as f:
            fill(f)
    except OSError as e:
        raise EvaluationError(f"Could not write {str(path)!r}: {e.strerror or e}.") from e


# ----------------------------------------------------------------------------------------------
# Self-contained HTML pages: tables and figures (embedded PNG), no external asset, no script.


@dataclass
class Table:
    """A table of an HTML page: one dict per row (the first row's keys are the columns)."""

    rows: list[dict[str, Any]]
    caption: str = ""


@dataclass
class Preformatted:
    """Text shown as it is (monospace), e.g. a console table."""

    text: str


@dataclass
class Section:
    """A titled part of an HTML page. ``content``: paragraphs (``str``), :class:`Table`,
    :class:`Preformatted`, :class:`Image` and matplotlib figures (embedded as PNG, then closed)."""

    title: str
    content: list[Any] = field(default_factory=list)


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em auto;
       max-width: 1100px; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { font-size: 1.25em; margin-top: 1.8em;
     border-bottom: 1px solid #ddd; padding-bottom: 0.2em; }
table { border-collapse: collapse; margin: 0.6em 0 1em; font-size: 0.92em; }
caption { text-align: left; font-weight: 600; padding-bottom: 0.3em; white-space: nowrap; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; } th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1em 0; } img { max-width: 100%; height: auto; border: 1px solid #eee; }
pre { background: #f7f7f7; padding: 0.7em; overflow-x: auto; font-size: 0.85em; }
footer { margin-top: 2.5em; color: #666; font-size: 0.85em; }
"""


def _cell(v: Any) -> tuple[str, bool]:
    """A value's text in a table, and whether it is a number (right-aligned)."""
    if v is None:
        return "—", False
    if isinstance(v, bool | np.bool_):
        return ("yes" if v else "no"), False
    if isinstance(v, int | np.integer):
        return str(int(v)), True
    if isinstance(v, float | np.floating):
        return ("NaN" if not np.isfinite(v) else f"{float(v):.4g}"), True
    return str(v), False


def _html_table(t: Table) -> str:
    if not t.rows:
        return f"<p>{html.escape(t.caption)}: none.</p>" if t.caption else ""
    cols = list(t.rows[0])
    out = ["<table>"]
    if t.caption:
        out.append(f"<caption>{html.escape(t.caption)}</caption>")
    out.append("<tr>" + "".join(f"<th>{html.escape(str(c))}</th>" for c in cols) + "</tr>")
    for r in t.rows:
        cells = []
        for c in cols:
            text, num = _cell(r.get(c))
            cells.append(
                f'<td class="num">{html.escape(text)}</td>' if num else f"<td>{html.escape(text)}</td>"
            )
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def figure_png(fig: Any, *, dpi: float = 100.0, close: bool = True) -> bytes:
    """A matplotlib figure as PNG bytes (``figsize × dpi`` pixels); closes it unless ``close=False``."""
    from imuflow import plot

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        if close:
            plot.close(fig)
    return buf.getvalue()


@dataclass
class Image:
    """A PNG image for an HTML page (e.g. a figure already rendered with :func:`figure_png`,
    so a figure written to a file and shown on the page is drawn once)."""

    png: bytes
    caption: str = ""

    @property
    def size(self) -> tuple[int, int]:
        """Width and height in pixels, from the PNG header."""
        if self.png[:8] != b"\x89PNG\r\n\x1a\n" or len(self.png) < 24:
            raise ImuflowError("Expected `png` to hold a PNG image.")
        return int.from_bytes(self.png[16:20], "big"), int.from_bytes(self.png[20:24], "big")


def figure_image(fig: Any, *, dpi: float = 100.0) -> Image:
    """A matplotlib figure rendered once as an :class:`Image` (closed afterwards), its caption
    the figure's title."""
    sup = getattr(fig, "_suptitle", None)  # Figure.get_suptitle() needs matplotlib 3.8
    title = sup.get_text() if sup is not None else (fig.axes[0].get_title() if fig.axes else "")
    return Image(figure_png(fig, dpi=dpi), title)


def _html_image(img: Image, index: int) -> str:
    w, h = img.size
    data = base64.b64encode(img.png).decode("ascii")
    alt = html.escape(img.caption or f"figure {index}")
    return (
        f'<figure><img src="data:image/png;base64,{data}" width="{w}" height="{h}" alt="{alt}">'
        + (f"<figcaption>{alt}</figcaption>" if img.caption else "")
        + "</figure>"
    )


def html_page(title: str, sections: Sequence[Section], *, subtitle: str = "") -> str:
    """A self-contained HTML page: ``sections`` with tables, text and figures embedded as base64
    PNG; no external asset and no script, so it opens offline and can be mailed as one file.

    >>> table = Table([{"a": 1, "b": 0.5}, {"a": 2, "b": None}])
    >>> page = html_page("A test", [Section("Numbers", ["Two rows:", table])])
    >>> page.startswith("<!DOCTYPE html>"), "<td class=\\"num\\">0.5</td>" in page, "<script" in page
    (True, True, False)
    """
    from imuflow import __version__

    body = [f"<h1>{html.escape(title)}</h1>"]
    if subtitle:
        body.append(f"<p>{html.escape(subtitle)}</p>")
    n_fig = 0
    for sec in sections:
        body.append(f"<section><h2>{html.escape(sec.title)}</h2>")
        for item in sec.content:
            if isinstance(item, str):
                body.append(f"<p>{html.escape(item)}</p>")
            elif isinstance(item, Table):
                body.append(_html_table(item))
            elif isinstance(item, Preformatted):
                body.append(f"<pre>{html.escape(item.text)}</pre>")
            elif isinstance(item, Image) or hasattr(item, "savefig"):
                n_fig += 1
                body.append(_html_image(item if isinstance(item, Image) else figure_image(item), n_fig))
            else:
                raise ImuflowError(
                    f"Cannot put a {type(item).__name__} on a page: expected text, a Table, an Image "
                    "or a figure."
                )
        body.append("</section>")
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    body.append(
        f"<footer>Written by imuflow {html.escape(__version__)} on {stamp}, Python "
        f"{platform.python_version()}, numpy {np.__version__}.</footer>"
    )
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def write_html(
    path: str | os.PathLike[str], title: str, sections: Sequence[Section], *, subtitle: str = ""
) -> Path:
    """Writes :func:`html_page` to ``path`` (its folder is created); returns the path.

    >>> import tempfile, os
    >>> p = write_html(os.path.join(tempfile.mkdtemp(), "r", "page.html"), "T", [Section("S", ["text"])])
    >>> p.name, "<h2>S</h2>" in p.read_text(encoding="utf-8")
    ('page.html', True)
    """
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ImuflowError(f"Could not create the folder {str(out.parent)!r}: {e.strerror or e}.") from e
    page = html_page(title, sections, subtitle=subtitle)
    _write(out, lambda f: f.write(page))
    return out


def _no_figures(figures: bool) -> str | None:
    """Why a page has no figures, or ``None`` when it has them."""
    if not figures:
        return "Figures were not asked for."
    if not _has_matplotlib():
        return "Figures need matplotlib: pip install 'imuflow[plot]'."
    return None


def evaluation_html(
    results: Results,
    out_dir: str | os.PathLike[str],
    *,
    figures: bool = True,
    group_order: Sequence[str] | None = None,
    title: str = "Orientation filters evaluated",
) -> Path:
    """``out_dir/report.html``: the tables of :func:`markdown_report` and the figures of
    :func:`write_report` (bar chart per group, error versus parameter) on one self-contained page.

    >>> import tempfile
    >>> from imuflow.recording import Recording
    >>> from imuflow.evaluate import evaluate
    >>> q = np.tile([1.0, 0, 0, 0], (10, 1))
    >>> rec = Recording(gyr=np.zeros((10, 3)), acc=np.ones((10, 3)), rate=10.0, quat=q, name="t")
    >>> res = evaluate({"perfect": lambda g, a, m, r: q}, [rec], workers=1)
    >>> evaluation_html(res, tempfile.mkdtemp(), figures=False).name
    'report.html'
    """
    key = "total" if "total" in results.metrics else results.metrics[0]
    tables = _evaluation_tables(results, group_order)
    sections = [Section("Metrics", [_METRICS_NOTE])]
    sections += [Section(heading, [Table(rows)]) for heading, rows in tables[:1]]
    groups = Section("Per group", [Table(rows, heading) for heading, rows in tables[1:]])
    figs: list[Any] = []
    why = _no_figures(figures)
    if why is None:
        from imuflow import plot

        groups.content.append(plot.groups(results, key, group_order))
        figs = [f for f in (plot.parameter(results, name, key) for name in results.filters) if f is not None]
    else:
        groups.content.append(why)
    sections.append(groups)
    if figs:
        sections.append(Section("Error versus parameter", figs))
    failed = [r for r in results.runs if r["error"] is not None]
    if failed:
        rows = [
            {
                "filter": r["filter"],
                "params": r["params"] or "(defaults)",
                "trial": r["trial"],
                "error": r["error"],
            }
            for r in failed
        ]
        sections.append(Section("Failed runs (NaN in the tables)", [Table(rows)]))
    sections.append(Section("Provenance", [_provenance(results)]))
    return write_html(Path(out_dir) / "report.html", title, sections)


def _recording_rows(rec: Any, result: Any = None) -> list[dict[str, Any]]:
    n = len(rec)
    t = rec.time
    rows: list[dict[str, Any]] = [
        {"item": "name", "value": rec.name or "(none)"},
        {"item": "samples", "value": n},
        {"item": "rate (Hz)", "value": rec.nominal_rate if n > 1 or rec.rate else None},
        {"item": "duration (s)", "value": float(t[-1] - t[0]) if n > 1 else 0.0},
        {"item": "time base", "value": "regular (rate)" if rec.rate is not None else "timestamps"},
        {"item": "magnetometer", "value": rec.mag is not None},
        {"item": "reference orientation", "value": rec.quat is not None},
    ]
    missing = ~np.isfinite(rec.gyr).all(axis=1) | ~np.isfinite(rec.acc).all(axis=1)
    rows.append({"item": "rows with missing gyr/acc", "value": int(missing.sum())})
    gap = getattr(result, "gap", None)
    if gap is not None:
        rows.append({"item": "gaps (filter)", "value": int(np.asarray(gap).sum())})
    for k in ("file", "format", "source"):
        if k in rec.meta:
            rows.append({"item": k, "value": str(rec.meta[k])})
    return rows


def _settings_rows(filter: Any, settings: Any) -> list[dict[str, Any]]:
    s = dict(settings) if settings is not None else dict(getattr(filter, "settings", {}) or {})
    return [{"setting": k, "value": v} for k, v in s.items()]


def run_report(
    recording: Any,
    result: Any,
    out_dir: str | os.PathLike[str],
    *,
    filter: Any = None,
    settings: Any = None,
    seq: str = "ZYX",
    gimbal_tol: float | None = None,
    figures: bool = True,
    title: str | None = None,
    extra: Sequence[Section] = (),
) -> Path:
    """``out_dir/report.html``: one filter run on one recording, on a self-contained page.

    The recording (samples, rate, duration, channels, missing rows, gaps), the estimator and its
    settings (``filter``: the estimator object, or its name with ``settings`` a mapping), the
    run's diagnostics (rest, rejected accelerometer and magnetometer samples, the gyroscope-bias
    estimate), the orientation as Euler angles in ``seq`` with the rows within ``gimbal_tol``
    (rad, default 5°) of gimbal lock counted and shaded (:func:`imuflow.plot.orientation`), and —
    when the recording has a reference ``quat`` — the BROAD errors (9D, and with the constant
    heading offset removed) with their figure (:func:`imuflow.plot.error`). ``extra`` sections
    are appended. ``result`` is a :class:`~imuflow.filters.FilterResult` (or anything with
    ``quat``). Figures need matplotlib; without it (or ``figures=False``) the page says so.

    >>> import tempfile
    >>> import imuflow
    >>> from imuflow import simulate
    >>> rec = simulate.simulate(simulate.random_motion(5.0, 50.0, seed=1), seed=1, name="sim")
    >>> f = imuflow.ComplementaryFilter()
    >>> page = run_report(rec, f.run(rec), tempfile.mkdtemp(), filter=f, figures=False)
    >>> page.name, "total RMSE (°)" in page.read_text(encoding="utf-8")
    ('report.html', True)
    """
    from imuflow import metrics, rotation
    from imuflow.kinematics import DEFAULT_GIMBAL_TOL

    tol = DEFAULT_GIMBAL_TOL if gimbal_tol is None else float(gimbal_tol)
    q = np.asarray(result.quat)
    if len(q) != len(recording):
        raise ImuflowError(
            f"Expected the result to have {len(recording)} rows like the recording, got {len(q)}."
        )
    name = (
        filter
        if isinstance(filter, str)
        else (type(filter).__name__ if filter is not None else "(not given)")
    )
    why = _no_figures(figures)
    sections = [
        Section("Recording", [Table(_recording_rows(recording, result))]),
        Section(
            "Estimation",
            [
                Table(
                    [
                        {"item": "estimator", "value": name},
                        {"item": "frame", "value": getattr(result, "frame", None)},
                    ]
                ),
                Table(_settings_rows(filter, settings), "Settings"),
            ],
        ),
    ]
    if hasattr(result, "flags"):
        n = max(len(q), 1)
        bias = np.degrees(np.asarray(result.bias))
        diag = [
            {
                "diagnostic": "rest detected",
                "rows": int(result.rest.sum()),
                "share (%)": 100.0 * result.rest.sum() / n,
            },
            {
                "diagnostic": "accelerometer correction skipped",
                "rows": int(result.acc_rejected.sum()),
                "share (%)": 100.0 * result.acc_rejected.sum() / n,
            },
            *(
                [
                    {
                        "diagnostic": "magnetometer correction skipped",
                        "rows": int(result.mag_rejected.sum()),
                        "share (%)": 100.0 * result.mag_rejected.sum() / n,
                    }
                ]
                if recording.mag is not None  # a 6D run has no magnetometer to speak of
                else []
            ),
            {
                "diagnostic": "gyroscope missing (held)",
                "rows": int(result.gyr_missing.sum()),
                "share (%)": 100.0 * result.gyr_missing.sum() / n,
            },
        ]
        fin = bias[np.isfinite(bias).all(axis=1)]
        last = fin[-1] if len(fin) else np.full(3, np.nan)
        content: list[Any] = [Table(diag)]
        content.append(
            Table(
                [{"axis": a, "final (°/s)": float(last[k])} for k, a in enumerate("xyz")],
                "Gyroscope-bias estimate at the end",
            )
        )
        sections.append(Section("Diagnostics", content))
    if why is None and hasattr(result, "flags"):
        from imuflow import plot

        sections.append(
            Section(
                "Signals and diagnostics",
                [
                    "The raw signals on one time axis with the rows where the filter found rest, "
                    "skipped a correction, held a missing gyroscope row or saw a gap.",
                    plot.signals(recording, result),
                ],
            )
        )
    ang = rotation.to_euler(q, seq, suppress_warnings=True)
    near = int(np.sum(rotation.singularity_distance(ang, seq) <= tol))
    orient: list[Any] = [
        f"Euler angles in the sequence {seq} (scipy's naming; seed Table 1). {near} of {len(q)} rows are "
        f"within {np.degrees(tol):.3g}° of gimbal lock, where the first and third angles are ill-defined "
        "(the quaternion is not)."
    ]
    if why is None:
        from imuflow import plot

        orient.append(plot.orientation(result, recording, seq=seq, gimbal_tol=tol))
    else:
        orient.append(why)
    sections.append(Section("Orientation", orient))
    if recording.quat is not None:
        mask = recording.mask
        e9 = metrics.broad_errors(q, recording.quat, mask)
        e6 = metrics.broad_errors(q, recording.quat, mask, remove_heading=True)
        rows = [
            {
                "scoring": "as estimated",
                "total RMSE (°)": e9.total,
                "heading RMSE (°)": e9.heading,
                "inclination RMSE (°)": e9.inclination,
                "samples": e9.samples,
            },
            {
                "scoring": f"heading offset removed ({e6.heading_offset:.3g}°)"
                if e6.heading_offset is not None
                else "heading offset removed",
                "total RMSE (°)": e6.total,
                "heading RMSE (°)": e6.heading,
                "inclination RMSE (°)": e6.inclination,
                "samples": e6.samples,
            },
        ]
        err: list[Any] = [
            "BROAD's errors (Laidig et al., Data 6(7):72, 2021) of the estimate against the recording's "
            "reference, over its scored samples.",
            Table(rows),
        ]
        if why is None:
            from imuflow import plot

            err.append(plot.error({name: result}, recording))
        sections.append(Section("Error against the reference", err))
    sections += list(extra)
    head = title or f"imuflow run: {recording.name or 'recording'}"
    return write_html(Path(out_dir) / "report.html", head, sections, subtitle=f"{name} on {len(q)} samples.")


def track_report(
    recording: Any,
    track: Any,
    out_dir: str | os.PathLike[str],
    *,
    settings: Any = None,
    figures: bool = True,
    title: str | None = None,
) -> Path:
    """``out_dir/report.html``: the positions of one recording (:func:`imuflow.position.track`)
    on a self-contained page.

    The recording, the tracker's settings, the summary (path length, strides, zero-velocity share,
    the distance from start to end, and — when the recording has a reference ``pos`` — the errors
    against it after the heading is aligned), the trajectory from above and the height over time
    with the stance phases (:func:`imuflow.plot.trajectory`, the reference dashed), and the stride
    table. ``track`` is a :class:`~imuflow.position.TrackResult`.

    >>> import tempfile
    >>> from imuflow import position
    >>> walk = position.simulate_walk(strides=4, rate=100.0)
    >>> rec = walk.ideal()
    >>> tr = position.track(rec.gyr, rec.acc, rate=100.0)
    >>> page = track_report(rec, tr, tempfile.mkdtemp(), figures=False)
    >>> "strides" in page.read_text(encoding="utf-8")
    True
    """
    from imuflow import position

    pos = np.asarray(track.pos)
    if len(pos) != len(recording):
        raise ImuflowError(
            f"Expected the track to have {len(recording)} rows like the recording, got {len(pos)}."
        )
    st = track.strides
    n = len(st)
    summary: list[dict[str, Any]] = [
        {"item": "path length (m)", "value": position.distance(pos)},
        {"item": "strides", "value": n},
        {"item": "mean stride length (m)", "value": float(np.nanmean(st.length)) if n else None},
        {"item": "zero-velocity samples (%)", "value": 100.0 * float(np.mean(track.zupt))},
        {"item": "start to end, horizontal (m)", "value": float(np.hypot(*(pos[-1, :2] - pos[0, :2])))},
    ]
    for k, v in dict(track.info).items():
        summary.append({"item": k.replace("_", " "), "value": v})
    content: list[Any] = [Table(summary)]
    if recording.pos is not None:
        errs = position.summary(pos, recording.pos)
        content.append(Table([{"error": k, "value": v} for k, v in errs.items()], "Against the reference"))
    why = _no_figures(figures)
    sections = [
        Section("Recording", [Table(_recording_rows(recording))]),
        Section(
            "Tracker", [Table([{"setting": k, "value": str(v)} for k, v in dict(settings or {}).items()])]
        ),
        Section("Summary", content),
    ]
    if why is None:
        from imuflow import plot

        fig = plot.trajectory(track, reference=recording.pos)
        sections.append(Section("Trajectory", ["From above, and the height over time.", fig]))
    else:
        sections.append(Section("Trajectory", [why]))
    rows = [
        {
            "stride": i,
            "start (s)": float(track.time[st.start[i]]),
            "duration (s)": float(st.duration[i]),
            "length (m)": float(st.length[i]),
            "speed (m/s)": float(st.speed[i]),
            "clearance (m)": float(st.clearance[i]),
            "height change (m)": float(st.height_change[i]),
        }
        for i in range(n)
    ]
    sections.append(Section("Strides", [Table(rows)] if rows else ["No stride was found."]))
    head = title or f"imuflow track: {recording.name or 'recording'}"
    return write_html(Path(out_dir) / "report.html", head, sections, subtitle=f"{len(pos)} samples.")


def kinematics_report(
    kinematics: Any,
    out_dir: str | os.PathLike[str],
    *,
    rate: float | None = None,
    calibration: Any = None,
    figures: bool = True,
    title: str | None = None,
) -> Path:
    """``out_dir/report.html``: an arm's joint angles (:func:`imuflow.kinematics.arm_kinematics`)
    on a self-contained page: how it was calibrated (method, notes, each segment's mounting), the
    range of motion of every ISB angle (gimbal-flagged rows left out of the first and third), the
    angles over time with their ranges (:func:`imuflow.plot.joint_angles`), and the reach of the
    hand from the shoulder.

    >>> import tempfile
    >>> from imuflow import kinematics
    >>> sim = kinematics.simulate_arm("elbow_flexion", repetitions=1)
    >>> kin = kinematics.arm_kinematics(sim.segments, sim.model)
    >>> page = kinematics_report(kin, tempfile.mkdtemp(), rate=sim.rate, figures=False)
    >>> "flexion" in page.read_text(encoding="utf-8")
    True
    """
    from imuflow import kinematics as K

    joints = [j for j in (kinematics.shoulder, kinematics.elbow, kinematics.wrist) if j is not None]
    rows = []
    for j in joints:
        rom = K.range_of_motion(j)
        for k, name in enumerate(j.names):
            rows.append(
                {
                    "joint": f"{j.side} {j.joint}",
                    "angle": name,
                    "min (°)": float(np.degrees(rom.minimum[k])),
                    "max (°)": float(np.degrees(rom.maximum[k])),
                    "range (°)": float(np.degrees(rom.range[k])),
                }
            )
    sections = []
    if calibration is not None:
        cal_rows = [{"item": "method", "value": calibration.method}]
        cal_rows += [{"item": "note", "value": n} for n in calibration.notes]
        mounts = [
            {"segment": k, "mounting (w, x, y, z)": ", ".join(f"{v:.3f}" for v in np.asarray(m))}
            for k, m in calibration.mounts.items()
        ]
        sections.append(
            Section("Calibration", [Table(cal_rows), Table(mounts, "Sensor-to-segment mountings")])
        )
    sections.append(Section("Range of motion", [Table(rows)]))
    why = _no_figures(figures)
    if why is None:
        from imuflow import plot

        sections.append(Section("Joint angles", [plot.joint_angles(kinematics, rate)]))
    else:
        sections.append(Section("Joint angles", [why]))
    reach = np.linalg.norm(np.asarray(kinematics.positions.hand), axis=1)
    sections.append(
        Section(
            "Hand",
            [
                Table(
                    [
                        {"item": "largest reach from the shoulder (m)", "value": float(np.nanmax(reach))},
                        {
                            "item": "path length of the hand (m)",
                            "value": K.path_length(kinematics.positions.hand),
                        },
                    ]
                )
            ],
        )
    )
    n = len(kinematics.elbow.angles)
    head = f"imuflow kinematics: {title}" if title else "imuflow kinematics"
    return write_html(Path(out_dir) / "report.html", head, sections, subtitle=f"{n} samples.")
