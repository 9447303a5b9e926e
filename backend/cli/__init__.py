"""The ``interject`` command line: one entry point for demos, sweeps, training, studies and benchmarks.

The commands live in :mod:`backend.cli.experiments` (simulations) and :mod:`backend.cli.study` (user
studies); each parses options and hands over to the package that does the work.
"""

from __future__ import annotations

import typer

from backend.cli import experiments, study

app = typer.Typer(help="Interject: EVOI-querying robots, their simulations and user studies.", no_args_is_help=True)
app.add_typer(experiments.sweep_app, name="sweep")
app.add_typer(experiments.demo_app, name="demo")
app.add_typer(experiments.evaluate_app, name="evaluate")
app.add_typer(experiments.train_app, name="train")
app.command("calibrate")(experiments.calibrate)
app.command("robustness")(experiments.robustness)
app.command("compare")(experiments.compare)
app.command("power")(experiments.power)
app.command("report")(study.report)
app.command("replay")(study.replay)
app.command("bots")(study.bots)
app.command("bench")(experiments.bench)
app.add_typer(study.protocol_app, name="protocol")
app.add_typer(study.db_app, name="db")
app.command("serve")(study.serve)
