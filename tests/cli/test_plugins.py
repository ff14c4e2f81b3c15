"""Sub-commands from other packages (entry-point group cosim.commands): how `cosim report` and `cosim build-fmus`
reach the command line without the engine importing the application."""
from __future__ import annotations

import importlib.metadata
import sys

import pytest

from cosim.cli import build_parser, main
from cosim.cli import plugins

PLUGIN = '''
def register(sub):
    p = sub.add_parser("hello", help="say hello")
    p.add_argument("name", help="whom to greet")
    p.set_defaults(func=lambda args: print(f"hello {args.name}") or 0)


def clashing(sub):
    sub.add_parser("run", help="a second run")


def broken(sub):
    raise RuntimeError("no such thing")
'''


@pytest.fixture
def entry_points(tmp_path, monkeypatch):
    (tmp_path / "my_plugin.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "my_plugin", raising=False)
    found = [importlib.metadata.EntryPoint(name, f"my_plugin:{func}", plugins.ENTRY_POINT_GROUP)
             for name, func in (("hello", "register"), ("run", "clashing"), ("broken", "broken"))]
    real = importlib.metadata.entry_points
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda **kw: found if kw.get("group") == plugins.ENTRY_POINT_GROUP else real(**kw))


def test_a_plugin_command_runs_and_a_broken_or_clashing_one_is_skipped_with_a_note(entry_points, capsys):
    assert main(["hello", "world"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "hello world\n"
    assert "plug-in command 'broken' (my_plugin:broken) cannot be loaded: RuntimeError: no such thing" in captured.err
    assert "plug-in command 'run' (my_plugin:clashing) is skipped: cosim has a command of that name" in captured.err
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert "hello" in sub.choices and "--debug" in sub.choices["hello"]._option_string_actions
    assert sub.choices["run"].description is None and "--timeout" in sub.choices["run"]._option_string_actions


def test_the_engine_commands_are_there_without_any_plugin(monkeypatch):
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda **kw: [])
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert set(sub.choices) == {"run", "validate", "inspect", "graph", "plot", "sweep", "export-ssp", "export-fmu"}
