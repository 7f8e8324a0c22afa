"""The architecture rules: the core imports no plugin; plugins import only covplan's public modules;
no module imports another's private names."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


@pytest.mark.parametrize("path", sorted((REPO / "framework").rglob("*.py")), ids=lambda p: p.name)
def test_core_imports_no_plugin(path: Path) -> None:
    bad = {n for n in _imports(path) if n.split(".")[0] in ("covplan_plugins", "plugins", "framework")}
    assert not bad, f"{path.relative_to(REPO)} imports {bad}: the core must find plugins through entry points"


@pytest.mark.parametrize("path", sorted((REPO / "plugins").rglob("*.py")), ids=lambda p: str(p.relative_to(REPO)))
def test_plugins_do_not_import_the_source_tree_names(path: Path) -> None:
    bad = {n for n in _imports(path) if n.split(".")[0] in ("plugins", "framework")}
    assert not bad, f"{path.relative_to(REPO)} imports {bad}: use the installed names covplan / covplan_plugins"


def test_installed_names_only() -> None:
    import covplan
    import covplan_plugins

    assert Path(covplan.__file__).parent == REPO / "framework"
    assert Path(covplan_plugins.__file__).parent == REPO / "plugins"
    import subprocess
    import sys

    # -I: no current directory on sys.path, so only what is installed counts
    code = "import importlib.util as u; print(u.find_spec('framework'), u.find_spec('plugins'))"
    out = subprocess.run([sys.executable, "-I", "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == "None None", f"'framework'/'plugins' are importable when installed: {out.stdout}"


def _from_imports(path: Path) -> list[tuple[str, str, int]]:
    """(module, imported name, line) of every absolute ``from module import name``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return [(node.module, a.name, node.lineno) for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 for a in node.names]


SOURCES = sorted((REPO / "framework").rglob("*.py")) + sorted((REPO / "plugins").rglob("*.py"))


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(REPO)))
def test_no_private_name_is_imported_from_another_module(path: Path) -> None:
    bad = [f"{mod}.{name} (line {line})" for mod, name, line in _from_imports(path)
           if name.startswith("_") and not name.startswith("__")]
    assert not bad, f"{path.relative_to(REPO)} imports private names {bad}: make them public where they live"


@pytest.mark.parametrize("path", sorted((REPO / "plugins").rglob("*.py")), ids=lambda p: str(p.relative_to(REPO)))
def test_plugins_import_only_public_covplan_modules(path: Path) -> None:
    bad = [f"{mod} (line {line})" for mod, _, line in _from_imports(path)
           if mod.split(".")[0] == "covplan" and any(p.startswith("_") for p in mod.split(".")[1:])]
    bad += [n for n in _imports(path) if n.split(".")[0] == "covplan" and any(p.startswith("_") for p in n.split(".")[1:])]
    assert not bad, f"{path.relative_to(REPO)} imports covplan's private modules {bad}"
#: plugin packages that may import another: OMPL's transit falls back to the visibility graph
CROSS_PLUGIN_FALLBACKS = {("transit", "transit")}


@pytest.mark.parametrize("path", sorted((REPO / "plugins").rglob("*.py")), ids=lambda p: str(p.relative_to(REPO)))
def test_plugins_do_not_import_other_kinds_plugins(path: Path) -> None:
    kind = path.relative_to(REPO / "plugins").parts[0]
    others = {n.split(".")[1] for n in _imports(path) if n.startswith("covplan_plugins.") and len(n.split(".")) > 1}
    bad = {o for o in others if o != kind and (kind, o) not in CROSS_PLUGIN_FALLBACKS}
    assert not bad, (f"{path.relative_to(REPO)} imports the {sorted(bad)} plugins: shared code belongs in covplan "
                     "(covplan.geometry), not in another plugin")
