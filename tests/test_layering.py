"""The layering of DESIGN.md and docs/architecture.md, checked on the source: what each package may import."""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _modules(path):
    """Every absolute module a file imports (``a.b`` for ``from a.b import c`` and ``import a.b``)."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def _tops(path):
    return {m.split(".")[0] for m in _modules(path)}


def test_factors_import_gtsam_numpy_and_only_the_constants_of_fgsar():
    for path in (REPO / "factors").glob("*.py"):
        mods = _modules(path)
        extra = {m.split(".")[0] for m in mods if m != "fgsar.constants"} - {"gtsam", "numpy", "factors", "__future__",
                                                                               "functools",
                                                                               "dataclasses"}
        assert not extra, f"{path.name} imports {extra}"


def test_constants_import_nothing():
    assert _modules(REPO / "fgsar" / "constants.py") == set()


def test_core_imports_analysis_only_in_the_cli_and_gtsam_only_in_the_graph():
    graph = REPO / "fgsar" / "estimators" / "graph"
    for path in (REPO / "fgsar").rglob("*.py"):
        imps = _tops(path)
        assert "matplotlib" not in imps, path
        if path.name != "cli.py" or path.parent != REPO / "fgsar":
            assert "analysis" not in imps, f"{path.relative_to(REPO)} imports analysis (the CLI wires it in)"
        if graph not in path.parents:
            assert "gtsam" not in imps and "factors" not in imps, path


def test_no_module_is_over_600_lines():
    for folder in ("fgsar", "factors"):
        for path in (REPO / folder).rglob("*.py"):
            n = len(path.read_text().splitlines())
            assert n <= 600, f"{path.relative_to(REPO)}: {n} lines"


def test_c_and_the_wgs84_axis_are_written_once():
    hits = {}
    for folder in ("fgsar", "factors", "analysis"):
        for path in (REPO / folder).rglob("*.py"):
            text = path.read_text()
            for const in ("299792458", "6378137"):
                if const in text:
                    hits.setdefault(const, []).append(str(path.relative_to(REPO)))
    assert hits == {"299792458": ["fgsar/constants.py"], "6378137": ["fgsar/constants.py"]}, hits
