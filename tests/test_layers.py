"""The package's layers: no import cycle between subpackages, none between the files of one subpackage
(in-function imports count), and every import points down the order
io/human/robot -> model/teacher/synth -> pipeline/physics -> train/evaluate -> cli (docs/architecture.md),
with the top-level modules (errors, files, parallel, paths, metrics) below all of them."""

from __future__ import annotations

import ast
from itertools import pairwise
from pathlib import Path

import ikmr_cli

ROOT = Path(ikmr_cli.__file__).parent
LAYERS: tuple[tuple[str, ...], ...] = (
    ("io", "human", "robot"),
    ("model", "teacher", "synth"),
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


def _module(path: Path, root: Path = ROOT) -> str:
    """The dotted name of the module a file under ``root`` is (a package for ``__init__.py``)."""
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(("ikmr_cli", *(parts[:-1] if parts[-1] == "__init__" else parts)))


def _absolute(node: ast.ImportFrom, path: Path, root: Path) -> str:
    """The absolute module a ``from ... import`` names (relative imports resolved)."""
    base, module = node.module or "", _module(path, root)
    if not node.level:
        return base
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    kept = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join([*kept, *filter(None, [base])])


def _imports(path: Path, root: Path = ROOT) -> list[tuple[str, int]]:
    """``(unit imported, line)`` for every ``ikmr_cli`` import of a module under ``root``, in functions too."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(_unit(a.name), node.lineno) for a in node.names if a.name.split(".")[0] == "ikmr_cli"]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, path, root)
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


def _module_imports(path: Path, modules: set[str], root: Path = ROOT) -> set[str]:
    """The modules of ``modules`` that a file imports, in functions too (``from pkg import mod`` names mod)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node, path, root)
            out |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names}
    return (out & modules) - {_module(path, root)}


def _cycle(graph: dict[str, set[str]], start: str) -> list[str] | None:
    """A chain of edges from ``start`` that comes back to it, if there is one."""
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


def _file_cycles(root: Path = ROOT) -> list[list[str]]:
    """Import chains between the files of one subpackage that come back to where they start."""
    files = {_module(p, root): p for p in sorted(root.rglob("*.py"))}
    cycles = []
    for package in sorted({p.relative_to(root).parts[0] for p in files.values() if len(p.relative_to(root).parts) > 1}):
        inside = {m for m in files if m.startswith(f"ikmr_cli.{package}.")}
        graph = {m: _module_imports(files[m], inside, root) for m in inside}
        found = {frozenset(c): c for m in sorted(graph) if (c := _cycle(graph, m))}
        cycles += found.values()
    return cycles


def _layer(unit: str) -> int:
    return LAYER[unit] if unit in SUBPACKAGES else 0


def test_every_subpackage_has_a_layer() -> None:
    assert SUBPACKAGES == set(LAYER), "place each subpackage in LAYERS (and docs/architecture.md)"


def test_no_import_cycle_between_subpackages() -> None:
    edges = _edges()
    graph: dict[str, set[str]] = {}
    for src, dst in edges:
        graph.setdefault(src, set()).add(dst)

    cycles = {unit: chain for unit in graph if (chain := _cycle(graph, unit))}
    assert not cycles, "; ".join(" -> ".join(f"{a} ({edges[a, b]})" for a, b in pairwise(c)) for c in cycles.values())


def test_no_import_cycle_between_the_files_of_a_subpackage() -> None:
    cycles = _file_cycles()
    assert not cycles, "; ".join(" -> ".join(c) for c in cycles)


def test_a_lazy_import_back_is_a_file_cycle(tmp_path: Path) -> None:
    """A cycle closed by an import inside a function, or by ``from pkg import mod``, is found."""
    pkg = tmp_path / "pipeline"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from ikmr_cli.pipeline.b import f\n")
    (pkg / "b.py").write_text("def f():\n    from ikmr_cli.pipeline import a\n")
    (pkg / "c.py").write_text("from ikmr_cli.pipeline import b\n")
    assert [set(c) for c in _file_cycles(tmp_path)] == [{"ikmr_cli.pipeline.a", "ikmr_cli.pipeline.b"}]
    (pkg / "b.py").write_text("def f():\n    pass\n")
    assert _file_cycles(tmp_path) == []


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
