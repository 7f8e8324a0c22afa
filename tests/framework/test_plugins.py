"""Plugin discovery: entry points (built-ins and a third-party package), duplicates, blocking."""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from covplan import hookimpl
from covplan.errors import PluginError
from covplan.interfaces import Options, Stitcher
from covplan.plugins import build_registry, get_plugin_manager

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "covplan-example-plugin"


def test_builtins_come_through_entry_points():
    pm = get_plugin_manager()
    names = {name for name, _ in pm.list_name_plugin()}
    assert {"covplan-decomposition", "covplan-stitching", "covplan-transit", "covplan-pattern"} <= names
    dists = {dist.project_name for _, dist in pm.list_plugin_distinfo()}
    assert "covplan-slam" in dists  # the distribution; the import name stays covplan
    reg = build_registry(pm)
    assert reg.get("pattern", "boustrophedon").distribution == "covplan-slam"


def test_without_entry_points_no_plugin_is_registered():
    reg = build_registry(get_plugin_manager(load_entrypoints=False))
    assert reg.entries() == []


class _Dupe(Stitcher):
    name = "in_order"
    description = "a second plugin with a taken name"

    def stitch(self, patterns, start, transit):  # pragma: no cover - never called
        return []


def _fake_distribution(monkeypatch, module: types.ModuleType, dist_name: str) -> None:
    """Make importlib.metadata report one more distribution with a 'covplan' entry point."""

    class EP:
        name = dist_name
        group = "covplan"
        value = module.__name__

        def load(self):
            return module

    class Dist:
        entry_points = [EP()]
        metadata = {"name": dist_name}

        @property
        def name(self):
            return dist_name

        @property
        def _normalized_name(self):
            return dist_name

    real = importlib.metadata.distributions
    monkeypatch.setattr(importlib.metadata, "distributions", lambda **kw: [*real(**kw), Dist()])


def test_duplicate_names_are_an_error_naming_both_packages(monkeypatch):
    mod = types.ModuleType("covplan_dupe_plugin")

    @hookimpl
    def covplan_register(registry):
        registry.add("stitching", _Dupe)

    mod.covplan_register = covplan_register
    _fake_distribution(monkeypatch, mod, "covplan-dupe")
    with pytest.raises(PluginError) as info:
        build_registry(get_plugin_manager())
    msg = str(info.value)
    assert "in_order" in msg and "'covplan-slam'" in msg and "'covplan-dupe'" in msg


def test_disable_plugins_env_blocks_an_entry_point(monkeypatch):
    monkeypatch.setenv("COVPLAN_DISABLE_PLUGINS", "covplan-stitching")
    reg = build_registry(get_plugin_manager())
    assert "in_order" not in reg.names("stitching")
    assert "boustrophedon" in reg.names("pattern")


def test_registering_a_non_plugin_class_is_refused():
    from covplan.registry import Registry

    with pytest.raises(PluginError, match="is not a Stitcher"):
        Registry().add("stitching", Options)


@pytest.fixture(scope="module")
def example_site(tmp_path_factory) -> Path:
    """The example package installed (no deps) into a private directory, as a user would."""
    target = tmp_path_factory.mktemp("site")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", str(target), str(EXAMPLE)],
        capture_output=True, text=True,
    )
    if proc.returncode != 0:
        pytest.fail(f"installing the example plugin failed:\n{proc.stdout}\n{proc.stderr}")
    return target


def _covplan(args: list[str], site: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(site))
    return subprocess.run([sys.executable, "-m", "covplan.cli", *args], capture_output=True, text=True, env=env, cwd=cwd)


def test_third_party_package_is_listed(example_site, tmp_path):
    proc = _covplan(["plugins"], example_site, tmp_path)
    assert proc.returncode == 0, proc.stderr
    line = next(ln for ln in proc.stdout.splitlines() if "sorted_sweep" in ln)
    assert "[covplan-example-plugin]" in line


def test_third_party_plugin_is_selected_from_a_mission(example_site, tmp_path):
    mission = tmp_path / "m.yaml"
    mission.write_text(
        "name: ext\narea: {polygon: [[0, 0], [6, 0], [6, 3], [0, 3]]}\nrobot: {coverage_width: 0.5}\n"
        "decomposition: {plugin: whole}\nstitching: {plugin: sorted_sweep, axis_deg: 90}\ntransit: straight\n"
    )
    proc = _covplan(["plan", str(mission), "--out", str(tmp_path / "out"), "--no-figures"], example_site, tmp_path)
    assert proc.returncode == 0, proc.stderr
    resolved = (tmp_path / "out" / "mission.resolved.yaml").read_text()
    assert "sorted_sweep" in resolved and "axis_deg: 90" in resolved
    bad = tmp_path / "bad.yaml"
    bad.write_text(mission.read_text().replace("axis_deg: 90", "axis: 90"))
    proc = _covplan(["validate", str(bad)], example_site, tmp_path)
    assert proc.returncode == 2 and "'sorted_sweep' has no option 'axis'" in proc.stderr


# ----- plugins whose extra is not installed ------------------------------------------------

MISSION_WITH = """\
name: extra
area: {polygon: [[0, 0], [6, 0], [6, 3], [0, 3]]}
robot: {plugin: ROBOT}
transit: {plugin: TRANSIT}
"""


@pytest.mark.parametrize("stage,plugin,module,extra", [
    ("transit", "ompl", "ompl", "ompl"),
    ("robot", "create2", "serial", "create2"),
])
def test_a_plugin_without_its_extra_fails_validation_naming_it(tmp_path, monkeypatch, stage, plugin, module, extra):
    from click.testing import CliRunner

    from covplan.cli import cli
    from covplan.errors import MissionError
    from covplan.mission import load_mission

    text = MISSION_WITH.replace("ROBOT", "simulated").replace("TRANSIT", "visibility")
    text = text.replace({"transit": "visibility", "robot": "simulated"}[stage], plugin)
    path = tmp_path / "m.yaml"
    path.write_text(text)
    reg = build_registry(get_plugin_manager())
    monkeypatch.setitem(sys.modules, module, None)  # as if the extra were not installed
    entry = reg.get(stage, plugin, check=False)
    assert not entry.available and entry.missing() == [module]
    with pytest.raises(MissionError) as info:
        load_mission(path, reg)
    err = info.value
    assert err.field == f"{stage}.plugin" and err.line == (4 if stage == "transit" else 3)
    assert f"pip install 'covplan-slam[{extra}]'" in err.message and f"'{module}'" in err.message
    res = CliRunner().invoke(cli, ["validate", str(path)])
    assert res.exit_code == 2
    assert f"covplan-slam[{extra}]" in res.output
    listing = CliRunner().invoke(cli, ["plugins"])
    line = next(ln for ln in listing.output.splitlines() if ln.strip().startswith(plugin + " "))
    assert f"not usable here: pip install 'covplan-slam[{extra}]'" in line


def test_requirements_are_checked_at_validation_not_at_import(monkeypatch):
    """Registering (and listing) a plugin never imports its optional modules."""
    for mod in ("ompl", "serial"):
        monkeypatch.setitem(sys.modules, mod, None)  # an import would now raise ImportError
    reg = build_registry(get_plugin_manager())
    assert {"ompl"} <= set(reg.names("transit")) and {"create2", "simulated"} <= set(reg.names("robot"))
    assert reg.get("transit", "visibility").available
