"""The import direction of docs/architecture.md: a module imports only its own layer or lower ones, and
no group of modules imports itself in a circle. Imports inside functions count too."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

# lowest first; a module may import its own layer and the ones before it
LAYERS: list[tuple[str, ...]] = [
    ("tpil._version", "tpil.errors", "tpil.checkpoint", "tpil.outputs", "tpil.cliconfig"),
    ("tpil.envs",),
    ("tpil.data",),
    ("tpil.models", "tpil.losses", "tpil.metrics"),
    ("tpil.evaluate", "tpil.probes", "tpil.offpath"),
    ("tpil.train",),
    ("tpil.rl",),
    ("tpil.viz",),
    ("tpil.reproduce", "tpil.report"),
    ("tpil.cli", "tpil", "tpil.api", "tpil.demo"),  # the facade re-exports (lazily) from below
]


def modules() -> dict[str, Path]:
    out = {}
    for f in sorted((SRC / "tpil").rglob("*.py")):
        parts = list(f.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = f
    return out


def layer(module: str) -> int:
    best, depth = -1, -1
    for i, names in enumerate(LAYERS):
        for n in names:
            inside = module == n or (n != "tpil" and module.startswith(n + "."))  # the root: itself only
            if inside and n.count(".") > depth:
                best, depth = i, n.count(".")
    if best < 0:
        raise AssertionError(f"{module} is in no layer of tests/test_architecture.py: add it")
    return best


def imports(path: Path, module: str, known: set[str]) -> set[str]:
    """The tpil modules ``path`` imports (``from a import b`` counts as ``a.b`` when that is a module)."""
    found: set[str] = set()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + [base]
                ).strip(".")
            for a in node.names:
                found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in known else base)
    return {m for m in found if m == "tpil" or m.startswith("tpil.")}


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {m: {i for i in imports(p, m, known) if i != m} for m, p in mods.items()}


def test_every_import_goes_down_the_layers() -> None:
    bad = [
        f"{m} (layer {layer(m)}) imports {i} (layer {layer(i)})"
        for m, deps in graph().items()
        for i in sorted(deps)
        if layer(i) > layer(m)
    ]
    assert not bad, "imports that go up a layer:\n" + "\n".join(bad)


def find_cycle(g: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``g`` (a package importing its own submodules is not one), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(g.get(m, ())):
            if m.startswith(d + "."):  # a submodule uses its package's API: the package runs first anyway
                continue
            if state.get(d) == 1:
                return stack[stack.index(d) :] + [d]
            if d in g and not state.get(d):
                found = visit(d)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(g):
        if not state.get(m):
            found = visit(m)
            if found:
                return found
    return None


def test_no_import_cycle() -> None:
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_checker_sees_an_upward_import_and_a_cycle() -> None:
    assert layer("tpil.evaluate") > layer("tpil.models")
    assert layer("tpil.train.trainer") > layer("tpil.evaluate")  # train uses evaluate, never the reverse
    with pytest.raises(AssertionError, match="no layer"):
        layer("tpil.nowhere")
    assert find_cycle({"tpil.a": {"tpil.b"}, "tpil.b": {"tpil.c"}, "tpil.c": {"tpil.a"}}) == [
        "tpil.a", "tpil.b", "tpil.c", "tpil.a"
    ]  # fmt: skip
    assert find_cycle({"tpil.a": {"tpil.b"}, "tpil.b": set()}) is None


@pytest.mark.parametrize(
    "module", ["tpil", "tpil.losses", "tpil.metrics", "tpil.models", "tpil.data.dataset"]
)
def test_light_modules_do_not_load_pybullet(module: str) -> None:
    code = f"import sys, {module}; print('pybullet' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_no_module_over_400_lines_no_function_over_60() -> None:
    """A module that grows past 400 lines, or a function past 60, has grown a second job: split it."""
    long_files, long_functions = [], []
    for module, path in modules().items():
        text = path.read_text()
        if text.count("\n") > 400:
            long_files.append(f"{module}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > 60:
                    long_functions.append(f"{module}.{node.name}: {n} lines")
    assert not long_files and not long_functions, long_files + long_functions
    assert (SRC / "tpil" / "cli.py").read_text().count("\n") <= 250  # the parser and its table
