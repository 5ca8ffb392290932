"""The CLI imports only the command group a run names (issue 27: serial start of a population)."""
from __future__ import annotations

import argparse
import importlib
import subprocess
import sys

import pytest

from couplings.cli import _COMMAND_MODULES, COMMANDS, build_parser, command_of


def _registered(module: str) -> set:
    sub = argparse.ArgumentParser().add_subparsers()
    importlib.import_module(f"couplings.cli.{module}").register(sub)
    return set(sub.choices)


def test_command_table_matches_what_each_module_registers():
    for module in _COMMAND_MODULES:
        assert {c for c, m in COMMANDS.items() if m == module} == _registered(module), module
    full = build_parser()._subparsers._group_actions[0].choices
    assert set(full) == set(COMMANDS)


@pytest.mark.parametrize("argv, expected", [
    (["population", "--n", "5"], "population"), (["-v", "sweep", "--vary", "x=1"], "sweep"),
    (["--help"], None), ([], None), (["-v"], None), (["nosuch"], "nosuch")])
def test_command_of(argv, expected):
    assert command_of(argv) == expected


def test_named_command_parser_has_only_its_group():
    choices = build_parser("population")._subparsers._group_actions[0].choices
    assert set(choices) == {"population", "sensitivity", "sweep"}
    # an unknown name gets every command, so argparse lists them in its error
    assert set(build_parser("nosuch")._subparsers._group_actions[0].choices) == set(COMMANDS)


def test_a_run_imports_only_its_command_module():
    code = ("import sys\nfrom couplings.cli import main\n"
            "try:\n    main(['population', '--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m.startswith('couplings.cli.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    loaded = out.strip().splitlines()[-1]
    assert "couplings.cli.sweep" in loaded
    for other in ("study", "check", "identify", "mitigate", "rom"):
        assert f"couplings.cli.{other}'" not in loaded, loaded


def test_unknown_command_error_lists_the_commands(capsys):
    from couplings.cli import main
    assert main(["nosuch"]) == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'nosuch'" in err and "population" in err and "bounce" in err
