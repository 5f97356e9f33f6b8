"""The package's layers: no import cycle between subpackages, and every import points down the order
io/human/robot -> model/teacher -> pipeline/physics -> train/evaluate -> cli (docs/architecture.md),
with the top-level modules (errors, files, parallel, paths, metrics) below all of them."""

from __future__ import annotations

import ast
from itertools import pairwise
from pathlib import Path

import ikmr_cli

ROOT = Path(ikmr_cli.__file__).parent
LAYERS: tuple[tuple[str, ...], ...] = (
    ("io", "human", "robot"),
    ("model", "teacher"),
    ("pipeline", "physics"),
    ("train", "evaluate"),
    ("cli",),
)
SUBPACKAGES = {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()}
LAYER = {name: i + 1 for i, names in enumerate(LAYERS) for name in names}  # 0: the top-level modules


def _unit(dotted: str) -> str:
    """The subpackage (or top-level module, or the package itself: ``""``) a dotted name lies in."""
    parts = dotted.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path, root: Path = ROOT) -> list[tuple[str, int]]:
    """``(unit imported, line)`` for every ``ikmr_cli`` import of a module under ``root``, in functions too."""
    module = ".".join(("ikmr_cli", *path.relative_to(root).with_suffix("").parts))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(_unit(a.name), node.lineno) for a in node.names if a.name.split(".")[0] == "ikmr_cli"]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join([*package.split(".")[: len(package.split(".")) - node.level + 1], *filter(None, [base])])
            if base.split(".")[0] != "ikmr_cli":
                continue
            if base == "ikmr_cli":  # ``from ikmr_cli import paths, __version__``
                out += [(a.name if (root / a.name).is_dir() or (root / f"{a.name}.py").is_file() else "",
                         node.lineno) for a in node.names]
            else:
                out.append((_unit(base), node.lineno))
    return out


def _edges() -> dict[tuple[str, str], str]:
    """Imports between subpackages (and top-level modules): (from, to) -> one place that does it."""
    edges: dict[tuple[str, str], str] = {}
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        src = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        for dst, line in _imports(path):
            if dst and dst != src:
                edges.setdefault((src, dst), f"{rel}:{line}")
    return edges


def _layer(unit: str) -> int:
    return LAYER[unit] if unit in SUBPACKAGES else 0


def test_every_subpackage_has_a_layer() -> None:
    assert SUBPACKAGES == set(LAYER), "place each subpackage in LAYERS (and docs/architecture.md)"


def test_no_import_cycle_between_subpackages() -> None:
    edges = _edges()
    graph: dict[str, set[str]] = {}
    for src, dst in edges:
        graph.setdefault(src, set()).add(dst)

    def path_back(start: str) -> list[str] | None:
        """A chain of imports from ``start`` that comes back to it, if there is one."""
        stack, seen = [(start, [start])], set()
        while stack:
            node, chain = stack.pop()
            for nxt in graph.get(node, ()):
                if nxt == start:
                    return [*chain, start]
                if nxt not in seen:
                    seen.add(nxt)
                    stack.append((nxt, [*chain, nxt]))
        return None

    cycles = {unit: chain for unit in graph if (chain := path_back(unit))}
    assert not cycles, "; ".join(" -> ".join(f"{a} ({edges[a, b]})" for a, b in pairwise(c)) for c in cycles.values())


def test_imports_point_down_the_layers() -> None:
    upward = [f"{src} -> {dst} ({where})" for (src, dst), where in _edges().items() if _layer(dst) > _layer(src)]
    assert not upward, "imports against the layer order: " + "; ".join(upward)


def test_the_parser_sees_every_kind_of_import(tmp_path: Path) -> None:
    """The parser finds plain, from- and in-function imports (what the two tests above rely on)."""
    (tmp_path / "paths.py").write_text("")
    src = tmp_path / "m.py"
    src.write_text("import ikmr_cli.io.readers\nfrom ikmr_cli import paths, __version__\n\ndef f():\n"
                   "    from ikmr_cli.model import features\n")
    assert sorted(_imports(src, tmp_path)) == [("", 2), ("io", 1), ("model", 5), ("paths", 2)]
