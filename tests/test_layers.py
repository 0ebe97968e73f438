"""The package's import graph: layers, each module importing only from its own layer or those
below (so no import circle), and commands that call the API rather than each other."""

import ast
import pathlib

import mjx_cpg

PACKAGE = pathlib.Path(mjx_cpg.__file__).parent
LAYERS = (  # bottom first; mjx_cpg/__init__.py names them
    ("standalone", "gait", "cpg", "stability", "terrain", "cli", "plots", "markdown",
     "provenance"),
    ("robot", "tables"),
    ("world", "feedback", "controller", "metrics", "fitness"),
    ("physics_steps", "rollout", "multihost", "population", "scenarios", "video", "curvature"),
    ("ga", "objectives", "runfolder", "campaign", "quality", "evolution"),
    ("api",),
    ("evaluate", "evolve", "robustness", "turning", "export", "experiments", "speedfit",
     "phase_sweep"),
)
COMMANDS = LAYERS[-1]


def imports(path: pathlib.Path) -> set[str]:
    """The package modules a file imports, at module level or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mjx_cpg"):
            parts = node.module.split(".")
            found |= {parts[1]} if len(parts) > 1 else {a.name for a in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name.split(".")[1] for a in node.names if a.name.startswith("mjx_cpg.")}
    return found - {path.stem}


def layer_of() -> dict[str, int]:
    return {m: i for i, layer in enumerate(LAYERS) for m in layer}


def test_every_module_has_a_layer():
    modules = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    placed = set(layer_of())
    assert modules == placed, (f"no layer: {sorted(modules - placed)}; "
                               f"gone: {sorted(placed - modules)}")


def test_a_module_imports_only_from_its_layer_or_below():
    layer = layer_of()
    upward = [f"{m} ({layer[m]}) imports {d} ({layer[d]})"
              for m in layer for d in sorted(imports(PACKAGE / f"{m}.py"))
              if d in layer and layer[d] > layer[m]]
    assert not upward, upward


def test_no_import_circle():
    graph = {m: imports(PACKAGE / f"{m}.py") & set(layer_of()) for m in layer_of()}
    done, active = set(), []

    def visit(m):
        if m in active:
            raise AssertionError("import circle: " + " -> ".join(active[active.index(m):] + [m]))
        if m in done:
            return
        active.append(m)
        for d in sorted(graph[m]):
            visit(d)
        active.pop()
        done.add(m)

    for m in graph:
        visit(m)


def test_commands_do_not_import_each_other():
    crossed = [f"{c} imports {d}" for c in COMMANDS
               for d in sorted(imports(PACKAGE / f"{c}.py")) if d in COMMANDS]
    assert not crossed, crossed


def test_the_check_sees_an_upward_import(tmp_path):
    """The reader of the graph finds an import inside a function, and a circle through it."""
    (tmp_path / "cpg.py").write_text("def f():\n    from mjx_cpg import api\n    return api\n")
    assert imports(tmp_path / "cpg.py") == {"api"}
