"""Option errors of `controller`, `robot-sim` and `link-status`: one line, exit code 2,
before anything is built or any LCM socket opened."""

import pytest

from dreamer_drake.cli import main

SCENARIO = """
name: t
duration: 1.0
state_source: {source}
"""


@pytest.fixture
def scenario(tmp_path):
    def make(source="estimator"):
        p = tmp_path / f"{source}.yaml"
        p.write_text(SCENARIO.format(source=source))
        return str(p)
    return make


@pytest.mark.parametrize("argv, message", [
    (["controller", "--scenario", "{est}", "--watchdog-ms", "0"], "--watchdog-ms"),
    (["controller", "--scenario", "{est}", "--duration", "-1"], "--duration"),
    (["controller", "--scenario", "{est}", "--realtime-rate", "0"], "--realtime-rate"),
    (["controller", "--scenario", "{est}", "--sync-grace-ms", "-2"], "--sync-grace-ms"),
    (["controller", "--scenario", "{true}"], "state_source must be 'estimator'"),
    (["controller", "--scenario", "/nonexistent.yaml"], "not found"),
    (["controller", "--scenario", "{est}", "--set", "controller_period=1"], "controller_period"),
    (["robot-sim", "--scenario", "{est}", "--duration", "0"], "--duration"),
    (["robot-sim", "--scenario", "{est}", "--watchdog-ms", "-5"], "--watchdog-ms"),
    (["robot-sim", "--scenario", "{est}", "--damp-s", "nan"], "--damp-s"),
    (["link-status", "--interval", "0"], "--interval"),
    (["link-status", "--duration", "-1"], "--duration"),
])
def test_option_errors(argv, message, scenario, capsys):
    argv = [a.format(est=scenario("estimator"), true=scenario("true_state")) for a in argv]
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


@pytest.mark.parametrize("command", ["controller", "robot-sim", "link-status"])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as e:
        main([command, "--help"])
    assert e.value.code == 0
    assert "--lcm-url" in capsys.readouterr().out
