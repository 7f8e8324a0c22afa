"""A study's outputs: results.csv, the paired comparisons of summary.md, the figures."""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import statistics
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from covplan.ablate.store import ResultsDB
from covplan.ablate.study import (
    HIGHER_IS_BETTER,
    RESULTS_DB,
    TIE_TOLERANCE,
    GridPoint,
    LoadedStudy,
    expand_grid,
    load_study,
    show_value,
)

# ----- outputs -----------------------------------------------------------------------------------


def _metric_names(loaded: LoadedStudy, rows: Iterable[dict[str, Any]]) -> list[str]:
    names = list(loaded.study.metrics)
    extra = sorted({k for r in rows for k in r["metrics"]} - set(names))
    return names + extra


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, dict | list):
        return json.dumps(v, sort_keys=True)
    return v


def results_table(
    loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]]
) -> tuple[list[str], list[list[Any]]]:
    """The tidy table: area, seed, one column per axis, every metric, status, error."""
    have = [rows[p.config_hash] for p in points if p.config_hash in rows]
    metrics = _metric_names(loaded, have)
    header = ["area", "seed", *loaded.axis_names, *metrics, "status", "error"]
    table = []
    for p in points:
        r = rows.get(p.config_hash)
        if r is None:
            continue
        table.append([
            p.area, p.seed, *(_cell(p.axes[a]) for a in loaded.axis_names),
            *(_cell(r["metrics"].get(m)) for m in metrics), r["status"], r["error"] or "",
        ])
    return header, table


def _stats(values: list[float]) -> tuple[float, float, float, float]:
    return statistics.fmean(values), statistics.median(values), min(values), max(values)


def _fmt(v: float | None) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    a = abs(v)
    if a != 0 and (a >= 1e6 or a < 1e-3):
        return f"{v:.3e}"
    return f"{v:.4g}" if a < 1 else f"{v:.4f}".rstrip("0").rstrip(".") if a < 100 else f"{v:.1f}"


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float) or v is None:
        return None
    return float(v) if math.isfinite(v) else None


def _key(v: Any) -> str:
    return json.dumps(v, sort_keys=True)


@dataclass
class PairStats:
    """One metric of one pairwise comparison ``b`` vs ``a`` (b better = a win)."""

    axis: str
    a: Any
    b: Any
    metric: str
    pairs: int
    wins: int
    ties: int
    losses: int
    median_ratio: float | None


def paired_comparisons(
    loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]], metrics: list[str]
) -> list[PairStats]:
    """For each axis with two or more values and each pair (earlier ``a``, later ``b``) of them:
    runs paired on (area, seed, the other axes), both ok; wins/ties/losses of ``b`` and the
    median of b/a per metric. Larger is better for :data:`HIGHER_IS_BETTER`, smaller otherwise."""
    ok = {p.config_hash: (p, rows[p.config_hash]) for p in points
          if p.config_hash in rows and rows[p.config_hash]["status"] == "ok"}
    out: list[PairStats] = []
    for axis, values in loaded.study.axes.items():
        if len(values) < 2:
            continue
        others = [n for n in loaded.axis_names if n != axis]
        index: dict[tuple, dict[str, Any]] = {}
        for p, r in ok.values():
            k = (p.area, p.seed, *(_key(p.axes[o]) for o in others))
            index.setdefault(k, {})[_key(p.axes[axis])] = r["metrics"]
        for i, j in itertools.combinations(range(len(values)), 2):
            a, b = values[i], values[j]
            ka, kb = _key(a), _key(b)
            matched = [(g[ka], g[kb]) for g in index.values() if ka in g and kb in g]
            for m in metrics:
                wins = ties = losses = n = 0
                ratios = []
                for ma, mb in matched:
                    va, vb = _num(ma.get(m)), _num(mb.get(m))
                    if va is None or vb is None:
                        continue
                    n += 1
                    if abs(vb - va) <= TIE_TOLERANCE * max(abs(va), abs(vb), 1e-300):
                        ties += 1
                    elif (vb > va) == (m in HIGHER_IS_BETTER):
                        wins += 1
                    else:
                        losses += 1
                    if va != 0:
                        ratios.append(vb / va)
                    elif vb == 0:
                        ratios.append(1.0)
                med = statistics.median(ratios) if ratios else None
                out.append(PairStats(axis, a, b, m, n, wins, ties, losses, med))
    return out


def summary_markdown(loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]]) -> str:
    """``summary.md``: per axis combination statistics of each metric, then the paired comparisons."""
    st = loaded.study
    have = [(p, rows[p.config_hash]) for p in points if p.config_hash in rows]
    n_ok = sum(r["status"] == "ok" for _, r in have)
    n_failed = sum(r["status"] == "failed" for _, r in have)
    names = loaded.axis_names
    buf = io.StringIO()
    w = buf.write
    w(f"# Study `{st.name}`\n\n")
    w(f"- base mission: `{loaded.base_path}`\n- mode: {st.mode}\n")
    if st.overrides:
        w(f"- overrides: {', '.join(f'`{k}` = {show_value(v)}' for k, v in st.overrides.items())}\n")
    w(f"- axes: {', '.join(f'`{n}` ({len(v)})' for n, v in st.axes.items()) or 'none'}\n")
    w(f"- areas: {len(loaded.areas)}, seeds: {', '.join(map(str, loaded.seeds))}\n")
    w(f"- grid points: {len(points)}; recorded: {len(have)} (ok {n_ok}, failed {n_failed})"
      f"{'; missing: ' + str(len(points) - len(have)) if len(have) < len(points) else ''}\n\n")
    metrics = list(st.metrics)
    ok_rows = [(p, r) for p, r in have if r["status"] == "ok"]
    missing = [m for m in metrics if ok_rows and not any(_num(r["metrics"].get(m)) is not None for _, r in ok_rows)]
    if missing:
        w(f"> metric(s) not produced by any run: {', '.join(missing)}\n\n")
    w("## Per axis combination\n\nStatistics across areas and seeds, over the runs that succeeded.\n\n")
    combos: dict[str, tuple[dict[str, Any], list[dict[str, Any]], int]] = {}
    for p, r in have:
        k = _key([p.axes[n] for n in names])
        entry = combos.setdefault(k, (p.axes, [], 0))
        if r["status"] == "ok":
            entry[1].append(r["metrics"])
        else:
            combos[k] = (entry[0], entry[1], entry[2] + 1)
    for m in metrics:
        w(f"### `{m}`\n\n")
        w("| " + " | ".join([*(f"`{n}`" for n in names), "n", "failed", "mean", "median", "min", "max"]) + " |\n")
        w("|" + "---|" * (len(names) + 6) + "\n")
        for axes, ms, nfail in combos.values():
            vals = [v for v in (_num(x.get(m)) for x in ms) if v is not None]
            stats = [_fmt(s) for s in _stats(vals)] if vals else ["-"] * 4
            w("| " + " | ".join([*(str(show_value(axes[n])) for n in names), str(len(vals)), str(nfail), *stats]) + " |\n")
        w("\n")
    pairs = paired_comparisons(loaded, points, rows, metrics)
    if pairs:
        w("## Paired comparisons\n\n")
        w("Runs paired on (area, seed, the other axes), both ok. A *win* means the second value did "
          f"better (larger for {', '.join(sorted(HIGHER_IS_BETTER & set(metrics))) or 'no metric here'}, "
          "smaller otherwise); *ratio* is the median of second / first.\n\n")
        for (axis, _, _), group in itertools.groupby(pairs, key=lambda ps: (ps.axis, _key(ps.a), _key(ps.b))):
            group = list(group)
            w(f"### `{axis}`: {show_value(group[0].b)} vs {show_value(group[0].a)}\n\n")
            w("| metric | pairs | wins | ties | losses | median ratio |\n|---|---|---|---|---|---|\n")
            for ps in group:
                w(f"| `{ps.metric}` | {ps.pairs} | {ps.wins} | {ps.ties} | {ps.losses} | {_fmt(ps.median_ratio)} |\n")
            w("\n")
    failed = [(p, r) for p, r in have if r["status"] == "failed"]
    if failed:
        w(f"## Failed runs ({len(failed)})\n\n")
        for p, r in failed[:50]:
            first = (r["error"] or "").splitlines()[0] if r["error"] else ""
            w(f"- point {p.index + 1} ({p.describe()}): {first}\n")
        if len(failed) > 50:
            w(f"- ... and {len(failed) - 50} more (see results.csv)\n")
        w("\n")
    return buf.getvalue()


def write_figures(
    out: Path, loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]]
) -> list[Path]:
    """A box plot per metric across each varied axis, and length ratio vs vertex count."""
    from matplotlib.figure import Figure

    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    ok = [(p, rows[p.config_hash]["metrics"]) for p in points
          if p.config_hash in rows and rows[p.config_hash]["status"] == "ok"]
    written: list[Path] = []
    if not ok:
        return written
    names = [n for n in loaded.axis_names if len(loaded.study.axes[n]) > 1] or loaded.axis_names
    for m in loaded.study.metrics:
        if not any(_num(x.get(m)) is not None for _, x in ok):
            continue
        panels = names or [None]
        fig = Figure(figsize=(max(4.5, 4.0 * len(panels)), 4.2), dpi=110)
        for k, axis in enumerate(panels):
            ax = fig.add_subplot(1, len(panels), k + 1)
            values = loaded.study.axes[axis] if axis else [None]
            data, labels = [], []
            for v in values:
                vals = [y for p, x in ok if axis is None or _key(p.axes[axis]) == _key(v)
                        if (y := _num(x.get(m))) is not None]
                data.append(vals or [math.nan])
                label = "all" if axis is None else str(show_value(v))
                labels.append(label if vals else f"{label}\n(no ok run)")
            ax.boxplot(data, tick_labels=labels, showmeans=True)
            ax.set_xlabel(axis or "")
            ax.set_ylabel(m)
            ax.grid(True, axis="y", alpha=0.3)
        fig.suptitle(f"{loaded.study.name}: {m}")
        fig.tight_layout()
        path = fig_dir / f"box_{_safe(m)}.png"
        fig.savefig(path)
        written.append(path)
    pts = [(p, _num(x.get("n_vertices")), _num(x.get("length_ratio"))) for p, x in ok]
    pts = [(p, xv, yv) for p, xv, yv in pts if xv is not None and yv is not None]
    if pts:
        fig = Figure(figsize=(6.5, 4.8), dpi=110)
        ax = fig.add_subplot(1, 1, 1)
        groups: dict[str, list[tuple[float, float]]] = {}
        for p, xv, yv in pts:
            label = ", ".join(f"{n}={show_value(p.axes[n])}" for n in names) or "all"
            groups.setdefault(label, []).append((xv, yv))
        for label, xy in groups.items():
            ax.scatter([a for a, _ in xy], [b for _, b in xy], s=14, alpha=0.7, label=label)
        ax.set_xscale("log")
        ax.set_xlabel("vertices of the area (n_vertices)")
        ax.set_ylabel("length ratio (path / area-over-spacing bound)")
        ax.set_title(f"{loaded.study.name}: length ratio vs vertex count")
        ax.grid(True, alpha=0.3)
        if len(groups) > 1:
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = fig_dir / "length_ratio_vs_vertices.png"
        fig.savefig(path)
        written.append(path)
    return written


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def write_outputs(
    out: Path, loaded: LoadedStudy, points: list[GridPoint], rows: dict[str, dict[str, Any]], figures: bool = True
) -> list[Path]:
    """Write ``results.csv``, ``summary.md`` and (unless ``figures`` is False) the figures."""
    from covplan.outputs import atomic_write_text

    header, table = results_table(loaded, points, rows)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(table)
    atomic_write_text(out / "results.csv", buf.getvalue())
    atomic_write_text(out / "summary.md", summary_markdown(loaded, points, rows))
    written = [out / "results.csv", out / "summary.md"]
    if figures:
        written += write_figures(out, loaded, points, rows)
    return written


def report(study: str | Path | LoadedStudy, out_dir: str | Path | None = None, figures: bool = True) -> list[Path]:
    """Re-write the outputs of a study from its ``results.sqlite`` without running anything."""
    loaded = study if isinstance(study, LoadedStudy) else load_study(study)
    out = Path(out_dir) if out_dir is not None else loaded.default_out_dir()
    with ResultsDB(out / RESULTS_DB) as db:
        rows = db.rows()
    return write_outputs(out, loaded, expand_grid(loaded), rows, figures=figures)


def plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"
