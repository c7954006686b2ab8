"""The layering of DESIGN.md, checked on the source: what each package may import."""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _imports(path):
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def test_factors_import_only_gtsam_and_numpy():
    for path in (REPO / "factors").glob("*.py"):
        extra = _imports(path) - {"gtsam", "numpy", "factors", "__future__", "functools"}
        assert not extra, f"{path.name} imports {extra}"


def test_core_does_not_import_gtsam_matplotlib_or_analysis():
    allowed_gtsam = {"graph.py"}  # the graph estimator (issue 6)
    for path in (REPO / "fgsar").rglob("*.py"):
        imps = _imports(path)
        assert "matplotlib" not in imps, path
        # The application layer: the CLI draws figures through analysis, the Monte Carlo runner
        # scores each run against its truth with analysis.metrics (no estimator sees either).
        if path.name not in ("cli.py", "montecarlo.py"):
            assert "analysis" not in imps, path
        if path.name not in allowed_gtsam:
            assert "gtsam" not in imps and "factors" not in imps, path
