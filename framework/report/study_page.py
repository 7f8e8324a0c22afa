"""The study report: ``summary.html`` from a study's results.csv, summary.md and figures."""

from __future__ import annotations

import re
from pathlib import Path

from covplan.outputs import atomic_write_text
from covplan.report._common import (
    as_float,
    asset,
    esc,
    format_value,
    metric_unit,
    png_data_uri,
    read_csv,
)


def _inline_md(text: str) -> str:
    t = esc(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    t = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)
    return re.sub(r"(?<!\*)\*([^*]+)\*(?!\*)", r"<i>\1</i>", t)


def markdown_to_html(md: str) -> str:
    """A small Markdown subset: headings, pipe tables, lists, code blocks, paragraphs."""
    out: list[str] = []
    lines = md.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        s = line.strip()
        if s.startswith("```"):
            j = i + 1
            while j < len(lines) and not lines[j].strip().startswith("```"):
                j += 1
            out.append("<pre>" + esc("\n".join(lines[i + 1 : j])) + "</pre>")
            i = j + 1
        elif m := re.match(r"^(#{1,6})\s+(.*)", s):
            lvl = min(len(m.group(1)) + 1, 6)
            out.append(f"<h{lvl}>{_inline_md(m.group(2))}</h{lvl}>")
            i += 1
        elif s.startswith("|") and i + 1 < len(lines) and re.match(r"^\|?\s*:?-{2,}", lines[i + 1].strip()):
            def cells(row: str) -> list[str]:
                return [c.strip() for c in row.strip().strip("|").split("|")]

            head = cells(s)
            j = i + 2
            body = []
            while j < len(lines) and lines[j].strip().startswith("|"):
                body.append(cells(lines[j]))
                j += 1
            th = "".join(f"<th>{_inline_md(c)}</th>" for c in head)
            tb = "".join("<tr>" + "".join(
                f"<td class='{'num' if as_float(c) is not None else ''}'>{_inline_md(c)}</td>" for c in r) + "</tr>"
                for r in body)
            out.append(f"<table class='grid'><thead><tr>{th}</tr></thead><tbody>{tb}</tbody></table>")
            i = j
        elif re.match(r"^[-*+]\s+", s):
            items = []
            while i < len(lines) and re.match(r"^[-*+]\s+", lines[i].strip()):
                item = re.sub(r"^[-*+]\s+", "", lines[i].strip())
                items.append(f"<li>{_inline_md(item)}</li>")
                i += 1
            out.append("<ul>" + "".join(items) + "</ul>")
        elif not s:
            i += 1
        else:
            para = [s]
            i += 1
            while i < len(lines) and lines[i].strip() and not re.match(r"^(#|\||[-*+]\s|```)", lines[i].strip()):
                para.append(lines[i].strip())
                i += 1
            out.append(f"<p>{_inline_md(' '.join(para))}</p>")
    return "\n".join(out)


def _group_columns(rows: list[dict[str, str]], numeric: list[str]) -> list[str]:
    """The columns a study varies: text columns with several values, and dotted axis paths."""
    skip = {"seed", "status", "error", "run", "run_dir", "index", "repeat"}
    out = []
    for c in rows[0]:
        if c.lower() in skip:
            continue
        distinct = {r.get(c) for r in rows}
        if 1 < len(distinct) < len(rows) and (c not in numeric or "." in c):
            out.append(c)
    return out


def _bar_charts(rows: list[dict[str, str]]) -> str:
    """One small SVG bar chart per varying numeric column: its mean per combination of the axes."""
    if not rows:
        return ""
    if "status" in rows[0]:
        rows = [r for r in rows if r.get("status") in ("ok", "", None)] or rows
    cols = list(rows[0])
    numeric = [c for c in cols if all(as_float(r.get(c)) is not None for r in rows if r.get(c) not in ("", None))
               and any(as_float(r.get(c)) is not None for r in rows)]
    group_cols = _group_columns(rows, numeric)
    groups: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        key = ", ".join(f"{r.get(c)}" for c in group_cols) or "all"
        groups.setdefault(key, []).append(r)
    charts = []
    for c in numeric:
        if c in group_cols or c.lower() in ("seed", "repeat", "run", "index"):
            continue
        if len({r.get(c) for r in rows}) < 2:
            continue  # the same in every run: nothing to compare
        means = []
        for g, rs in groups.items():
            vals = [v for v in (as_float(r.get(c)) for r in rs) if v is not None]
            if vals:
                means.append((g, sum(vals) / len(vals), len(vals)))
        if not means:
            continue
        top = max(abs(m) for _, m, _ in means) or 1.0
        bh, w, lw = 22, 460, 170
        h = bh * len(means) + 10
        bars = "".join(
            f"<text x='0' y='{5 + k * bh + 15}'>{esc(g[:28])}</text>"
            f"<rect x='{lw}' y='{5 + k * bh + 3}' width='{max(1.0, abs(m) / top * (w - lw - 120)):.1f}' height='{bh - 6}' fill='#5c85d6'/>"
            f"<text x='{lw + abs(m) / top * (w - lw - 120) + 6:.1f}' y='{5 + k * bh + 15}'>{esc(format_value(m))} (n={n})</text>"
            for k, (g, m, n) in enumerate(means)
        )
        label, unit = metric_unit(c)
        charts.append(f"<figure><svg class='chart' viewBox='0 0 {w} {h}' width='{w}' height='{h}'>{bars}</svg>"
                      f"<figcaption>mean {esc(label)}{' [' + esc(unit) + ']' if unit and unit != 'count' else ''}"
                      f" by {esc(', '.join(group_cols) or 'all')}</figcaption></figure>")
        if len(charts) >= 12:
            break
    if not charts:
        return ""
    return f"<section id='plots'><h2>Plots</h2><div class='figs'>{''.join(charts)}</div></section>"




def build_study_html(study_dir: Path) -> str:
    """The summary page of a study directory as a string."""
    study_dir = Path(study_dir)
    rows = read_csv(study_dir / "results.csv")
    sections = []
    md_path = study_dir / "summary.md"
    if md_path.exists():
        sections.append("<section id='summary'>" + markdown_to_html(md_path.read_text(encoding="utf-8")) + "</section>")
    if rows:
        cols = list(rows[0])
        head = "".join(f"<th>{esc(c)}</th>" for c in cols)
        body = "".join(
            "<tr>" + "".join(
                f"<td class='num'>{esc(format_value(r.get(c)))}</td>" if as_float(r.get(c)) is not None
                else f"<td>{esc(r.get(c, ''))}</td>" for c in cols) + "</tr>"
            for r in rows
        )
        sections.append(
            f"<section id='results'><h2>Results ({len(rows)} runs)</h2><p class='muted'>Click a header to sort.</p>"
            f"<div style='overflow:auto'><table id='results-table' class='grid sortable'><thead><tr>{head}</tr></thead>"
            f"<tbody>{body}</tbody></table></div></section>"
        )
        sections.append(_bar_charts(rows))
    pngs = sorted(study_dir.glob("*.png")) + sorted((study_dir / "figures").glob("*.png"))
    if pngs:
        figs = "".join(f"<figure><img alt='{esc(p.stem)}' src='{png_data_uri(p)}'>"
                       f"<figcaption><code>{esc(p.relative_to(study_dir))}</code></figcaption></figure>" for p in pngs)
        sections.append(f"<section id='figures'><h2>Figures</h2><div class='figs'>{figs}</div></section>")
    if not sections:
        sections.append("<section><p class='muted'>No results.csv or summary.md in this study.</p></section>")
    title = esc(study_dir.name)
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>covplan study: {title}</title><style>{asset('report.css')}</style></head><body>"
        f"<header><h1>{title}</h1><p>study summary</p></header><main>"
        + "".join(s for s in sections if s)
        + f"</main><script>{asset('sortable.js')}</script></body></html>\n"
    )


def is_study_dir(path: Path) -> bool:
    """A study directory has results.csv or summary.md and no path.geojson of its own."""
    path = Path(path)
    return not (path / "path.geojson").exists() and (
        (path / "results.csv").exists() or (path / "summary.md").exists()
    )


def write_study_report(study_dir: str | Path) -> Path:
    """Write ``study_dir/summary.html`` from results.csv / summary.md (and PNGs) and return it."""
    study_dir = Path(study_dir)
    out = study_dir / "summary.html"
    atomic_write_text(out, build_study_html(study_dir))
    return out
