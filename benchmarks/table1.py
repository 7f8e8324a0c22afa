"""The paper's Table I on our five paper areas (missions/paper/area1..5.yaml).

Every area is planned with the BCD and MSA ear-clip decompositions x classic TSP / modified TSP
(the paper's) / optimal stitching. The table has the paper's columns: turns per decomposition
(with modified TSP stitching, as the paper's "new" method), path lengths per stitching (on the
MSA ear-clip cells, so only the stitching differs), plus coverage ratio and planning time of the
paper's method (MSA ear-clip + modified TSP; BCD's coverage alongside). A decomposition plugin that is not installed is
replaced by ``whole`` and flagged in the output.

    .venv/bin/python benchmarks/table1.py --out runs/table1

writes ``table1.csv``, ``table1.md`` (the pivoted table) and ``table1_long.csv`` (every run).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import yaml

from covplan.mission import load_mission
from covplan.planner import plan_mission
from covplan.plugins import default_registry

REPO = Path(__file__).resolve().parents[1]
AREAS = [REPO / "missions" / "paper" / f"area{i}.yaml" for i in range(1, 6)]
DECOMPOSITIONS = ["bcd", "msa_ear_clip"]
STITCHERS = ["classic_tsp", "modified_tsp", "optimal"]
COLUMNS = [
    "area",
    "vertices",
    "turns_bcd",
    "turns_msa_ear_clip",
    "length_classic_tsp_m",
    "length_modified_tsp_m",
    "length_optimal_m",
    "modified_le_classic",
    "coverage_ratio",
    "coverage_ratio_bcd",
    "planning_time_s",
    "cells_bcd",
    "cells_msa_ear_clip",
]


def run(out: Path) -> list[dict]:
    registry = default_registry()
    installed = set(registry.names("decomposition")) if hasattr(registry, "names") else None
    long_rows = []
    table = []
    for path in AREAS:
        base = yaml.safe_load(path.read_text(encoding="utf-8"))
        res: dict[tuple[str, str], dict] = {}
        used: dict[str, str] = {}
        for dec in DECOMPOSITIONS:
            chosen = dec if _has(registry, "decomposition", dec, installed) else "whole"
            used[dec] = chosen
            for st in STITCHERS:
                d = dict(base, decomposition={"plugin": chosen}, stitching={"plugin": st})
                plan = plan_mission(load_mission(d, registry), registry)
                m = plan.metrics
                res[dec, st] = m
                long_rows.append(
                    {
                        "area": base["name"],
                        "decomposition": dec if chosen == dec else f"{dec}->whole",
                        "stitching": st,
                        **{k: m[k] for k in ("n_vertices", "n_cells", "turns", "path_length_m",
                                             "transit_length_m", "coverage_ratio", "planning_time_s")},
                    }
                )
                print(f"{base['name']:12s} {chosen:13s} {st:13s} L={m['path_length_m']:9.3f} "
                      f"turns={m['turns']:4.0f} cells={m['n_cells']:3.0f} t={m['planning_time_s']:.3f}s",
                      file=sys.stderr)
        msa = "msa_ear_clip"
        lc, lm = res[msa, "classic_tsp"]["path_length_m"], res[msa, "modified_tsp"]["path_length_m"]
        table.append(
            {
                "area": base["name"] + ("" if used == {d: d for d in DECOMPOSITIONS} else " (whole)"),
                "vertices": int(res[msa, "modified_tsp"]["n_vertices"]),
                "turns_bcd": int(res["bcd", "modified_tsp"]["turns"]),
                "turns_msa_ear_clip": int(res[msa, "modified_tsp"]["turns"]),
                "length_classic_tsp_m": round(lc, 3),
                "length_modified_tsp_m": round(lm, 3),
                "length_optimal_m": round(res[msa, "optimal"]["path_length_m"], 3),
                "modified_le_classic": "yes" if lm <= lc + 1e-9 else "NO",
                "coverage_ratio": round(res[msa, "modified_tsp"]["coverage_ratio"], 4),
                "coverage_ratio_bcd": round(res["bcd", "modified_tsp"]["coverage_ratio"], 4),
                "planning_time_s": round(res[msa, "modified_tsp"]["planning_time_s"], 3),
                "cells_bcd": int(res["bcd", "modified_tsp"]["n_cells"]),
                "cells_msa_ear_clip": int(res[msa, "modified_tsp"]["n_cells"]),
            }
        )
    out.mkdir(parents=True, exist_ok=True)
    _write_csv(out / "table1.csv", table, COLUMNS)
    _write_csv(out / "table1_long.csv", long_rows, list(long_rows[0]))
    md = _markdown(table)
    (out / "table1.md").write_text(md, encoding="utf-8")
    print(md)
    return table


def _has(registry, kind: str, name: str, installed) -> bool:
    if installed is not None:
        return name in installed
    try:
        registry.get(kind, name)
        return True
    except Exception:
        return False


def _write_csv(path: Path, rows: list[dict], cols: list[str]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)


def _markdown(rows: list[dict]) -> str:
    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS) + "\n"
    return head + "".join("| " + " | ".join(str(r[c]) for c in COLUMNS) + " |\n" for r in rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "table1")
    run(ap.parse_args().out)


if __name__ == "__main__":
    main()
