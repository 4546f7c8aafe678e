"""angio-sweep bench-startup: times fresh processes and prints each command beside the interpreter alone."""

from __future__ import annotations

from angio_sweep.cli import main as cli


def test_bench_startup_prints_each_command_beside_the_bare_interpreter(capsys):
    assert cli.main(["bench-startup", "--repeat", "1", "--command=--version", "--command", "params"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("start-up, best of 1 fresh processes")
    assert "python -c pass" in lines[1] and "angio-sweep --version  (+" in lines[2] and "angio-sweep params" in lines[3]


def test_a_failing_command_is_an_error_not_a_time(capsys):
    assert cli.main(["bench-startup", "--repeat", "1", "--command", "no-such-command"]) == 2
    assert "angio-sweep no-such-command exited 2" in capsys.readouterr().err
    assert cli.main(["bench-startup", "--repeat", "0"]) == 2
