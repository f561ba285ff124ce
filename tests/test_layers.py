"""The layering rule of the README holds: every import (module-level or inside a function)
points down through the named layers, and nothing imports the CLI or a private name of
another package."""

from __future__ import annotations

import ast
from pathlib import Path

import rimless_jax

ROOT = Path(rimless_jax.__file__).parent

LAYERS = {
    # package: rank (a module may import packages of lower rank, and its own package)
    "cli": 10,
    "experiments": 9,
    "plotting": 8,
    "design": 7, "analysis": 7, "manipulator": 7, "continuation": 7,
    "control": 6,
    "gait": 5,
    "poincare": 4,
    "simulate": 3,
    "model": 2,
    "sos": 1, "numerics": 1,  # beside the stack: usable by any layer, importing only the base
    "errors": 0, "results": 0, "status": 0, "compilation_cache": 0, "runtime": 0, "__init__": 0,  # the base
}


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports():
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        here = ".".join(rel.parts)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("rimless_jax"):
                yield here, node.module, [a.name for a in node.names]
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("rimless_jax"):
                        yield here, a.name, []


def test_every_package_has_a_layer():
    pkgs = {p.name if p.is_dir() else p.stem for p in ROOT.iterdir() if not p.name.startswith((".", "_")) or p.name == "__init__.py"}
    pkgs = {p for p in pkgs if p != "__pycache__"}
    assert pkgs <= set(LAYERS), pkgs - set(LAYERS)


def test_imports_point_down_and_no_private_names_cross_packages():
    bad = []
    for here, target, names in _imports():
        src, dst = _package(here), _package(target)
        if src == dst or target == "rimless_jax" or LAYERS[src] == LAYERS[dst] == 0:
            continue
        if LAYERS[dst] >= LAYERS[src]:
            bad.append(f"{here} imports {target} (layer {dst} is not below {src})")
        bad += [f"{here} imports private {target}.{n}" for n in names if n.startswith("_")]
        if target.split(".")[-1].startswith("_") and not target.split(".")[-1].startswith("__"):
            bad.append(f"{here} imports private module {target}")
    assert not bad, "\n".join(bad)


def test_no_private_attributes_of_other_packages_modules():
    """``import rimless_jax.x.y as M`` then ``M._name`` is a private import too."""
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        here = ".".join(path.relative_to(ROOT.parent).with_suffix("").parts)
        tree = ast.parse(path.read_text())
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                aliases |= {(a.asname or a.name): a.name for a in node.names if a.name.startswith("rimless_jax")}
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("rimless_jax"):
                aliases |= {(a.asname or a.name): f"{node.module}.{a.name}" for a in node.names}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")
                    and _package(aliases[node.value.id]) != _package(here)):
                bad.append(f"{here} uses {aliases[node.value.id]}.{node.attr}")
    assert not bad, "\n".join(bad)
