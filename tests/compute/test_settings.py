"""Where jobs run and where their results go: settings and the CLI's options (backend.compute.settings)."""

from __future__ import annotations

from backend.compute import Compute, ComputeSettings


def test_the_environment_names_the_scheduler_and_the_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("INTERJECT_SCHEDULER", "tcp://10.0.0.1:8786")
    monkeypatch.setenv("INTERJECT_VAR_DIR", str(tmp_path))
    monkeypatch.delenv("INTERJECT_JOB_CACHE_DIR", raising=False)
    settings = ComputeSettings()
    assert settings.compute(2) == Compute(2, "tcp://10.0.0.1:8786", tmp_path / "jobs")
    assert settings.compute(2, "tcp://10.0.0.2:8786").scheduler == "tcp://10.0.0.2:8786"  # the option wins
    assert settings.compute(cache=False).cache_dir is None
    monkeypatch.setenv("INTERJECT_JOB_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert ComputeSettings().compute().cache_dir == tmp_path / "elsewhere"


def test_unset_means_local_processes(monkeypatch, tmp_path):
    monkeypatch.delenv("INTERJECT_SCHEDULER", raising=False)
    monkeypatch.setenv("INTERJECT_JOB_CACHE_DIR", str(tmp_path))
    assert ComputeSettings().compute() == Compute(0, None, tmp_path)


def test_a_sweep_command_passes_its_options_on(monkeypatch, tmp_path):
    from typer.testing import CliRunner

    import analysis.sweeps.gridworld as gridworld
    from backend.cli import app

    seen = []
    monkeypatch.setattr(gridworld, "run_gridworld_sweep", lambda config, **options: seen.append(options["compute"]))
    monkeypatch.setenv("INTERJECT_JOB_CACHE_DIR", str(tmp_path))
    command = ["sweep", "gridworld", "--map", "empty", "--out", str(tmp_path / "x.csv"), "--workers", "3"]
    for extra in (["--scheduler", "tcp://127.0.0.1:8786"], ["--no-cache"]):
        result = CliRunner().invoke(app, command + extra)
        assert result.exit_code == 0, result.output
    assert seen == [Compute(3, "tcp://127.0.0.1:8786", tmp_path), Compute(3, None, None)]
