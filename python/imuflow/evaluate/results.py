"""The outcome of an evaluation as one tidy table, and its summaries (BROAD's tables).

:class:`Results` holds one row per filter × setting × trial × metric and answers the questions of
D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD — A Benchmark for Robust Inertial Orientation
Estimation", *Data* 6(7):72, 2021 (CC-BY-4.0): the single setting that minimises the mean error
over all trials ("same parameters for all trials", :meth:`Results.best`), the per-trial optimum
(:meth:`Results.per_trial_best`) and the mean of the per-trial errors within each group of the
dataset (:meth:`Results.group_means`). Groups are whatever the dataset defines; no group name is
assumed. Exports go to CSV (no dependency), pandas and polars.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from imuflow._arrays import F64
from imuflow.evaluate.errors import EvaluationError, MissingDependencyError, UnknownNameError

__all__ = ["UNGROUPED", "Best", "Results", "format_params", "group_table", "main_groups"]

#: The group of every recording when the dataset defines no groups at all.
UNGROUPED = "all_trials"


def format_params(params: Mapping[str, Any]) -> str:
    """Parameters as text for tables: ``"tau_acc=3, rest=True"``.

    >>> format_params({"tau_acc": 3.0, "rest": True})
    'tau_acc=3, rest=True'
    """
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items())


@dataclass(frozen=True)
class Best:
    """The best setting of one filter: its index, parameters and score (degrees).

    ``group`` is the group it was chosen over, or ``None`` for all trials of the evaluation.
    """

    filter: str
    setting: int
    params: dict[str, Any]
    value: float
    metric: str
    group: str | None


class Results:
    """The tidy outcome of :func:`~imuflow.evaluate.evaluate`: one row per filter × setting × trial × metric.

    Attributes
    ----------
    rows : list of dict
        ``filter``, ``setting`` (index into the filter's grid), ``params`` (text), ``trial``,
        ``metric``, ``value`` (degrees).
    params : dict
        ``(filter, setting)`` → the parameter dict.
    runs : list of dict
        One per filter × setting × trial: ``seconds`` (estimation time), ``heading_offset``
        (degrees, 6D), ``error`` (text or None).
    trial_groups : dict
        trial → the groups of the dataset it belongs to.
    group_order : list of str
        Group names: ``group_order`` as given (the dataset's order), then any other group of
        ``trial_groups`` in first-seen order.
    wall_seconds : float
        Wall-clock time of the evaluation.
    """

    def __init__(
        self,
        rows: list[dict[str, Any]],
        params: dict[tuple[str, int], dict[str, Any]],
        runs: list[dict[str, Any]],
        trial_groups: dict[str, list[str]],
        wall_seconds: float = 0.0,
        group_order: Sequence[str] | None = None,
    ) -> None:
        self.rows = rows
        self.params = params
        self.runs = runs
        self.trial_groups = trial_groups
        used = {g for gs in trial_groups.values() for g in gs}
        order = [g for g in (group_order or ()) if g in used]
        for gs in trial_groups.values():
            order += [g for g in gs if g not in order]
        self.group_order = order
        self.wall_seconds = wall_seconds

    def __len__(self) -> int:
        return len(self.rows)

    def __repr__(self) -> str:
        f = sorted({r["filter"] for r in self.rows})
        return f"Results({len(self.rows)} rows; filters {f}; {len(self.trial_groups)} trials)"

    @property
    def filters(self) -> list[str]:
        """Filter labels in evaluation order.

        >>> _demo_results().filters
        ['tilt']
        """
        return list(dict.fromkeys(r["filter"] for r in self.rows))

    @property
    def metrics(self) -> list[str]:
        """Metric names in evaluation order.

        >>> _demo_results().metrics
        ['total', 'heading', 'inclination']
        """
        return list(dict.fromkeys(r["metric"] for r in self.rows))

    @property
    def overall(self) -> str | None:
        """The first group that holds every trial (BROAD's ``all_trials``), or ``None``.

        >>> _demo_results().overall
        'all_trials'
        """
        n = len(self.trial_groups)
        return next((g for g in self.group_order if len(self.members(g)) == n), None)

    def merge(self, other: Results) -> Results:
        """Both tables as one: settings of a filter with equal parameters become one setting.

        So evaluations of more parameter values, or of the same settings on more trials, can
        be combined (a trial evaluated twice with one setting keeps both rows: avoid that).

        >>> r = _demo_results()
        >>> len(r.merge(r).params)  # the same two settings
        2
        """
        params = dict(self.params)
        remap: dict[tuple[str, int], int] = {}
        for (f, k), p in other.params.items():
            same = [s for (g, s), q in params.items() if g == f and q == p]
            if same:
                remap[(f, k)] = same[0]
            else:
                new = 1 + max((s for (g, s) in params if g == f), default=-1)
                remap[(f, k)] = new
                params[(f, new)] = dict(p)

        def moved(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
            return [{**r, "setting": remap[(r["filter"], r["setting"])]} for r in rows]

        return Results(
            self.rows + moved(other.rows),
            params,
            self.runs + moved(other.runs),
            {**self.trial_groups, **other.trial_groups},
            self.wall_seconds + other.wall_seconds,
            self.group_order + [g for g in other.group_order if g not in self.group_order],
        )

    def values(self, filter: str, metric: str = "total") -> F64:
        """A ``(settings, trials)`` array of one filter's metric, trials in ``trials()`` order.

        >>> _demo_results().values("tilt", "total").round(6)
        array([[2., 2.],
               [1., 1.]])
        """
        trials = self.trials()
        ti = {t: i for i, t in enumerate(trials)}
        ns = 1 + max((s for (f, s) in self.params if f == filter), default=-1)
        if ns == 0:
            raise UnknownNameError(f"No results for filter {filter!r}; have {self.filters}.")
        out = np.full((ns, len(trials)), np.nan)
        for r in self.rows:
            if r["filter"] == filter and r["metric"] == metric:
                out[r["setting"], ti[r["trial"]]] = r["value"]
        return out

    def trials(self) -> list[str]:
        """Trial names in evaluation order.

        >>> _demo_results().trials()
        ['t1', 't2']
        """
        return list(self.trial_groups)

    def members(self, group: str | None) -> list[int]:
        """Indices (into :meth:`trials`) of the trials of ``group``; ``None``: all trials.

        >>> _demo_results().members("b")
        [1]
        """
        trials = self.trials()
        if group is None:
            return list(range(len(trials)))
        idx = [i for i, t in enumerate(trials) if group in self.trial_groups[t]]
        if not idx:
            raise UnknownNameError(f"No trial belongs to group {group!r}; groups: {self.group_order}.")
        return idx

    def best(self, metric: str = "total", group: str | None = None) -> dict[str, Best]:
        """Per filter, the one setting with the lowest mean ``metric`` over the group's trials.

        This is BROAD's "same parameters for all trials" rule (the TAGP when ``group`` is
        ``None``, all trials, and the metric is the total RMSE). Settings with a NaN on any trial
        of the group lose. ``Best.group`` names :attr:`overall` when all trials are one group.

        >>> b = _demo_results().best()["tilt"]
        >>> b.setting, b.params, round(b.value, 6), b.group
        (1, {'err': 1.0}, 1.0, 'all_trials')
        """
        out = {}
        idx = self.members(group)
        label = self.overall if group is None else group
        for f in self.filters:
            v = self.values(f, metric)[:, idx].mean(axis=1)
            v = np.where(np.isnan(v), np.inf, v)
            k = int(np.argmin(v))
            out[f] = Best(f, k, dict(self.params[(f, k)]), float(v[k]), metric, label)
        return out

    def per_trial_best(self, metric: str = "total") -> list[dict[str, Any]]:
        """Per filter and trial, the setting with the lowest ``metric`` (the per-trial optimum).

        >>> [(r["trial"], r["params"]) for r in _demo_results().per_trial_best()]
        [('t1', 'err=1'), ('t2', 'err=1')]
        """
        rows = []
        for f in self.filters:
            v = self.values(f, metric)
            for j, t in enumerate(self.trials()):
                col = np.where(np.isnan(v[:, j]), np.inf, v[:, j])
                k = int(np.argmin(col))
                rows.append(
                    {
                        "filter": f,
                        "trial": t,
                        "setting": k,
                        "params": format_params(self.params[(f, k)]),
                        "metric": metric,
                        "value": float(v[k, j]),
                    }
                )
        return rows

    def group_means(
        self, metrics: Sequence[str] | None = None, setting: str | Mapping[str, int] = "best"
    ) -> list[dict[str, Any]]:
        """Rows ``filter, setting, params, group, metric, value``: the mean over each group's trials.

        ``setting="best"`` takes each filter's :meth:`best` setting (by total RMSE over all
        trials, or the first metric when there is no total); ``"per_trial"`` averages each
        trial's own optimum (BROAD's "minimum value" rows); a dict filter → setting index
        picks explicitly.

        >>> [(r["group"], round(r["value"], 6)) for r in _demo_results().group_means(["total"])]
        [('all_trials', 1.0), ('a', 1.0), ('b', 1.0)]
        """
        mets = list(metrics) if metrics is not None else self.metrics
        key = "total" if "total" in self.metrics else self.metrics[0]
        rows = []
        for f in self.filters:
            if setting == "per_trial":
                k: int | None = None
            elif setting == "best":
                k = self.best(key)[f].setting
            elif isinstance(setting, Mapping):
                k = int(setting[f])
            else:
                raise EvaluationError(
                    f"Expected `setting` to be 'best', 'per_trial' or a dict, got {setting!r}."
                )
            for g in self.group_order:
                idx = self.members(g)
                for m in mets:
                    v = self.values(f, m)
                    val = float(np.nanmin(v, axis=0)[idx].mean()) if k is None else float(v[k, idx].mean())
                    rows.append(
                        {
                            "filter": f,
                            "setting": "per_trial" if k is None else k,
                            "params": "per trial" if k is None else format_params(self.params[(f, k)]),
                            "group": g,
                            "metric": m,
                            "value": val,
                        }
                    )
        return rows

    def to_pandas(self, expand_params: bool = True) -> Any:
        """The rows as a ``pandas.DataFrame`` (parameters as their own columns by default).

        >>> _demo_results().to_pandas().shape  # doctest: +SKIP
        (12, 7)
        """
        try:
            import pandas as pd
        except ImportError:
            raise MissingDependencyError("Results.to_pandas needs pandas: pip install pandas") from None
        return pd.DataFrame(self._records(expand_params))

    def to_polars(self, expand_params: bool = True) -> Any:
        """The rows as a ``polars.DataFrame`` (parameters as their own columns by default).

        >>> _demo_results().to_polars().shape  # doctest: +SKIP
        (12, 7)
        """
        try:
            import polars as pl
        except ImportError:
            raise MissingDependencyError("Results.to_polars needs polars: pip install polars") from None
        return pl.DataFrame(self._records(expand_params))

    def _records(self, expand_params: bool) -> list[dict[str, Any]]:
        if not expand_params:
            return [dict(r) for r in self.rows]
        names = list(dict.fromkeys(k for p in self.params.values() for k in p))
        out = []
        for r in self.rows:
            p = self.params[(r["filter"], r["setting"])]
            out.append({**r, **{f"param_{k}": p.get(k) for k in names}})
        return out

    def to_csv(self, path: str | os.PathLike[str], expand_params: bool = True) -> None:
        """Writes the tidy rows as CSV (no pandas needed).

        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "r.csv")
        >>> _demo_results().to_csv(p)
        >>> open(p).readline().strip()
        'filter,setting,params,trial,metric,value,param_err'
        """
        import csv

        recs = self._records(expand_params)
        cols = list(dict.fromkeys(k for r in recs for k in r))
        try:
            with open(path, "w", newline="", encoding="utf-8") as f:
                w = csv.DictWriter(f, fieldnames=cols)
                w.writeheader()
                w.writerows(recs)
        except OSError as e:
            raise EvaluationError(f"Could not write {os.fspath(path)!r}: {e.strerror or e}.") from e


def group_table(
    results: Results,
    metric: str = "total",
    setting: str = "best",
    group_order: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """One row per group: ``group``, ``trials`` and one column per filter (mean RMSE, degrees).

    ``setting`` as in :meth:`~imuflow.evaluate.Results.group_means`.

    >>> group_table(_demo_results())[:2]
    [{'group': 'all_trials', 'trials': 2, 'tilt': 1.0}, {'group': 'a', 'trials': 1, 'tilt': 1.0}]
    """
    rows = [r for r in results.group_means([metric], setting) if r["metric"] == metric]
    order = _order(results, group_order)
    out = []
    for g in order:
        row: dict[str, Any] = {"group": g, "trials": len(results.members(g))}
        for f in results.filters:
            row[f] = next(r["value"] for r in rows if r["filter"] == f and r["group"] == g)
        out.append(row)
    return out


def _order(results: Results, group_order: Sequence[str] | None) -> list[str]:
    have = results.group_order
    if group_order is None:
        return list(have)
    return [g for g in group_order if g in have] + [g for g in have if g not in group_order]


def main_groups(results: Results) -> list[str | None]:
    """The curves worth drawing (:func:`imuflow.plot.parameter`): all trials, and the first split
    of them the dataset lists.

    For BROAD that is ``all_trials``, ``undisturbed`` and ``disturbed``: the first groups, in the
    dataset's order, that do not overlap and together hold every trial. ``None`` is all trials.

    >>> main_groups(_demo_results())
    ['all_trials', 'a', 'b']
    """
    n = len(results.trials())
    out: list[str | None] = [results.overall]
    taken: set[int] = set()
    split: list[str] = []
    for g in results.group_order:
        m = set(results.members(g))
        if len(m) < n and not m & taken:
            split.append(g)
            taken |= m
            if len(taken) == n:
                return out + list(split)
    return out


def _demo_results() -> Results:
    """A small table for the doc examples: two trials, a constant tilt error of 2° or 1°.

    (The numbers :func:`~imuflow.evaluate.evaluate` gives for such an estimate: the total and
    inclination error are the tilt, the heading error is zero.)
    """
    rows, runs = [], []
    params = {("tilt", 0): {"err": 2.0}, ("tilt", 1): {"err": 1.0}}
    for (f, k), p in params.items():
        for t in ("t1", "t2"):
            base = {"filter": f, "setting": k, "params": format_params(p), "trial": t}
            err = p["err"]
            rows += [
                {**base, "metric": m, "value": v}
                for m, v in zip(("total", "heading", "inclination"), (err, 0.0, err), strict=True)
            ]
            runs.append({**base, "seconds": 0.0, "heading_offset": None, "error": None})
    return Results(rows, params, runs, {"t1": ["all_trials", "a"], "t2": ["all_trials", "b"]})
