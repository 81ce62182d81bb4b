"""The command lines' shared pieces (quadruped_grasp.cli_common): one spelling of each common
option with each CLI's default, the machine measured before the work, the command line."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from quadruped_grasp import cli_common
from quadruped_grasp.cli_common import REQUIRED, add_options, command_line, parse_args


def test_common_options_take_each_clis_default():
    parser = add_options(
        argparse.ArgumentParser(), json=Path("results/x.json"), seed=7, quiet=False
    )
    args = parser.parse_args([])
    assert args.json == Path("results/x.json") and args.seed == 7 and args.quiet is False
    args = parser.parse_args(["--json", "out/y.json", "--seed", "3", "--quiet"])
    assert args.json == Path("out/y.json") and args.seed == 3 and args.quiet is True
    args = add_options(argparse.ArgumentParser(), log_dir=None, mode="lockstep").parse_args([])
    assert args.log_dir is None and args.mode == "lockstep"


def test_a_required_option_and_a_refused_value(capsys):
    parser = add_options(argparse.ArgumentParser(), domain=REQUIRED, mode="lockstep")
    with pytest.raises(SystemExit):
        parser.parse_args([])
    assert "--domain" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parser.parse_args(["--domain", "3", "--mode", "fast"])
    assert parser.parse_args(["--domain", "3", "--mode", "realtime"]).mode == "realtime"


def test_a_cli_may_say_more_in_an_options_help_but_not_invent_one():
    parser = add_options(argparse.ArgumentParser(), threads=2, help={"threads": "ORT threads"})
    assert "ORT threads" in parser.format_help()
    with pytest.raises(ValueError, match="colour"):
        add_options(argparse.ArgumentParser(), colour="red")
    with pytest.raises(ValueError, match="seed"):
        add_options(argparse.ArgumentParser(), json=None, help={"seed": "not added"})


def test_the_machine_is_measured_after_parsing_before_the_work(monkeypatch):
    measured = []
    monkeypatch.setattr(cli_common, "machine_info", lambda: measured.append(1))
    parser = add_options(argparse.ArgumentParser(), seed=0)
    assert parse_args(parser, ["--seed", "4"]).seed == 4 and measured == [1]
    with pytest.raises(SystemExit):
        parse_args(parser, ["--seed", "four"])
    assert measured == [1]  # a refused command line measures nothing


def test_the_command_line_a_result_records(monkeypatch):
    assert command_line("python -m x", ["--a", "1"]) == "python -m x --a 1"
    monkeypatch.setattr(cli_common.sys, "argv", ["x.py", "--b"])
    assert command_line("python -m x") == "python -m x --b"
