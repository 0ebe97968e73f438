"""The README's Python API example runs as written, and its commands' modules exist."""

import ast
import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_the_python_api_example_runs_as_written(tmp_path, monkeypatch, capsys):
    (example,) = python_blocks(README.read_text())
    monkeypatch.chdir(tmp_path)
    exec(compile(example, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert re.match(r"-?\d+\.\d\d cm/s, fell: (True|False), fitness -?\d+\.\d{3}$", out[0]), out
    walked = ast.literal_eval(out[1])  # {case name: fell}
    assert list(walked) == ["flat", "slope -8 deg", "slope +8 deg", "push paper"]
    assert (tmp_path / "walk.png").stat().st_size > 10_000
    run = tmp_path / "runs" / "api-example"
    for name in ("config.json", "log.jsonl", "table.json", "best-table.json", "fitness.png"):
        assert (run / name).is_file(), name
    assert str(run.relative_to(tmp_path)) in out[2]


COMMANDS = sorted({c for c in re.findall(r"^\| `(\w+)[ `]", README.read_text(), re.M)
                   if c != "python"})  # the table's header: `python -m mjx_cpg.`


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_of_the_readme_is_a_module(command):
    assert (README.parent / "mjx_cpg" / f"{command}.py").is_file(), command
