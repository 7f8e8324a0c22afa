"""Resume: after a kill at any moment, --resume completes the grid with no duplicate and no loss."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from covplan.ablate import run_study

HERE = Path(__file__).parent

STUDY = {
    "name": "resume-test",
    "base": "missions/base.yaml",
    "areas": ["areas/*.geojson"],
    "seeds": [1, 2],
    "axes": {"decomposition.plugin": ["sleepy"], "decomposition.sleep_s": [0.0, 0.01]},
    "metrics": ["path_length_m"],
}


def _rows(db: Path) -> dict[str, tuple]:
    con = sqlite3.connect(db)
    try:
        return {h: (s, f, a) for h, s, f, a in con.execute(
            "SELECT config_hash, status, finished_at, attempts FROM runs")}
    finally:
        con.close()


def _count(db: Path) -> int:
    con = sqlite3.connect(db)
    try:
        dup = con.execute("SELECT COUNT(*) - COUNT(DISTINCT config_hash) FROM runs").fetchone()[0]
        assert dup == 0
        return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    finally:
        con.close()


def test_resume_runs_only_what_is_missing_and_retries_failed_on_request(write_study, stub_factory):
    path = write_study(STUDY)
    first = run_study(path, workers=2, registry_factory=stub_factory, progress="none", figures=False)
    assert first.ran == 12
    db = first.db_path
    con = sqlite3.connect(db)
    hashes = [h for (h,) in con.execute("SELECT config_hash FROM runs ORDER BY point_index")]
    # as if the study had been killed: three runs never recorded, one recorded as failed
    con.executemany("DELETE FROM runs WHERE config_hash = ?", [(h,) for h in hashes[:3]])
    con.execute("UPDATE runs SET status = 'failed', error = 'simulated', metrics = '{}' WHERE config_hash = ?",
                (hashes[5],))
    con.commit()
    con.close()
    before = _rows(db)

    resumed = run_study(path, workers=2, registry_factory=stub_factory, progress="none", resume=True,
                        figures=False)
    assert (resumed.ran, resumed.skipped, resumed.ok, resumed.failed) == (3, 9, 11, 1)
    after = _rows(db)
    assert set(after) == set(hashes) and _count(db) == 12
    assert all(after[h] == before[h] for h in before)  # nothing kept was run again
    assert after[hashes[5]][0] == "failed"

    retried = run_study(path, workers=2, registry_factory=stub_factory, progress="none", resume=True,
                        retry_failed=True, figures=False)
    assert (retried.ran, retried.ok, retried.failed) == (1, 12, 0)
    final = _rows(db)
    assert final[hashes[5]][0] == "ok" and final[hashes[5]][2] == 2  # attempts
    assert all(final[h] == after[h] for h in hashes if h != hashes[5])
    assert _count(db) == 12


_CHILD = """
import sys
sys.path.insert(0, {here!r})
import ablate_stubs
from covplan.ablate import run_study
run_study({study!r}, workers=2, registry_factory=ablate_stubs.make_registry, progress="log", figures=False)
"""


def test_resume_after_sigkill_loses_nothing_and_duplicates_nothing(write_study):
    study = dict(STUDY, seeds=[1, 2, 3, 4], axes={"decomposition.plugin": ["sleepy"],
                                                  "decomposition.sleep_s": [0.25, 0.3]})
    path = write_study(study)
    db = path.parent / "resume-test" / "results.sqlite"
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD.format(here=str(HERE), study=str(path))],
        start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 60
        done = 0
        while time.monotonic() < deadline and child.poll() is None:
            if db.exists():
                try:
                    done = _count(db)
                except sqlite3.OperationalError:
                    done = 0
                if done >= 3:
                    break
            time.sleep(0.05)
        assert child.poll() is None, child.stderr.read().decode()
        os.killpg(child.pid, signal.SIGKILL)  # the driver and its workers, mid-study
    finally:
        child.wait(timeout=30)
    killed_at = _rows(db)
    assert 3 <= len(killed_at) < 24, "the kill must land mid-study"

    import ablate_stubs

    resumed = run_study(path, workers=2, registry_factory=ablate_stubs.make_registry, progress="none",
                        resume=True, figures=False)
    assert resumed.skipped == len(killed_at) and resumed.ran == 24 - len(killed_at)
    assert (resumed.ok, resumed.failed) == (24, 0)
    final = _rows(db)
    assert _count(db) == 24 and len(final) == 24
    assert all(final[h] == killed_at[h] for h in killed_at)  # rows written before the kill are intact
    assert all(attempts == 1 for _, _, attempts in final.values())
