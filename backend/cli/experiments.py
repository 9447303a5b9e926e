"""``interject`` commands for the simulations: demos, sweeps, training, evaluation, calibration, benchmarks."""

from __future__ import annotations

from dataclasses import replace
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from backend.envs.tasks import DEFAULT_PRIOR

if TYPE_CHECKING:
    from backend.compute import Compute
    from models.driving.artifact import Role

sweep_app = typer.Typer(help="Simulation sweeps with simulated experts (Pareto frontiers).", no_args_is_help=True)
demo_app = typer.Typer(help="Short demonstrations that need nothing but this package.", no_args_is_help=True)
evaluate_app = typer.Typer(help="Evaluate trained Q-libraries on held-out tasks.", no_args_is_help=True)
train_app = typer.Typer(
    help="Train Q-libraries (stable-baselines3), with checkpoints and resume.", no_args_is_help=True
)

#: options every sweep takes
SweepCsv = Annotated[Path, typer.Option(help="CSV file to write, one row per (method, parameter).")]
SweepPlot = Annotated[Path | None, typer.Option(help="PNG file for the Pareto frontiers.")]
SweepGrids = Annotated[
    list[str] | None,
    typer.Option(help="METHOD=V1,V2,... (repeatable; METHOD= leaves the method out); default: the paper's grids."),
]
LibrarySeed = Annotated[int, typer.Option(help="Seed of the library's tasks or goals.")]
ExpertBeta = Annotated[float, typer.Option(help="Precision of the robot's model of the person (and of the expert).")]


class ExpertKind(StrEnum):
    """The simulated expert of a driving sweep or calibration (:class:`analysis.sweeps.driving.DrivingSweepConfig`)."""

    q = "q"
    bot = "bot"


class NetworkRole(StrEnum):
    """Whose network an evaluation loads (models.driving.artifact.Role): the robot's library or the people model."""

    robot = "robot"
    people = "people"


DrivingExpert = Annotated[
    ExpertKind,
    typer.Option(
        help="Simulated expert: q (the paper's Boltzmann on the true task's Q, prior tasks) or bot "
        "(interject bots' personas answering by the previews' outcomes).",
    ),
]
Workers = Annotated[int, typer.Option(help="Worker processes (0 = one per core).")]
Scheduler = Annotated[
    str | None,
    typer.Option(
        help="Run the jobs on this Dask scheduler (tcp://host:8786) instead of local processes; default: "
        "INTERJECT_SCHEDULER (docs/cluster.md).",
    ),
]
Cache = Annotated[
    bool,
    typer.Option(
        help="Reuse the results of finished jobs from the job cache and store new ones, so a rerun computes only "
        "what is missing (INTERJECT_JOB_CACHE_DIR, default var/jobs).",
    ),
]
TeacherOption = Annotated[
    str,
    typer.Option(
        help="Who answers, as key=value pairs (analysis.teacher.parse_teacher): model=outcome|people_q|robot_q, "
        "beta, mistake, myopia, indifference; e.g. 'model=people_q,beta=5,mistake=0.1'. Default: --expert's.",
    ),
]


def compute_for(workers: int, scheduler: str | None, cache: bool) -> Compute:
    """Where a command's jobs run: its options, else the settings (:class:`backend.compute.ComputeSettings`)."""
    from backend.compute import ComputeSettings

    return ComputeSettings().compute(workers, scheduler, cache)


@sweep_app.command("gridworld")
def sweep_gridworld(
    map_name: Annotated[str, typer.Option("--map", help="GridWorld variant: empty, maze or rooms.")],
    out: SweepCsv,
    plot: SweepPlot = None,
    episodes: Annotated[int, typer.Option(help="Episodes per (method, parameter) point.")] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the goal and answer randomness.")] = 0,
    expert: Annotated[str, typer.Option(help="Simulated expert: 'boltzmann' or 'argmax'.")] = "boltzmann",
    beta: Annotated[
        float, typer.Option(help="Precision of the robot's human model (and of a Boltzmann expert).")
    ] = 10.0,
    every: Annotated[
        int, typer.Option(help="Run every k-th parameter of each grid (a thinner sweep at a k-th of the cost).")
    ] = 1,
    workers: Workers = 0,
    scheduler: Scheduler = None,
    cache: Cache = True,
) -> None:
    """Run the paper's GridWorld parameter grids for EVOI, Uncertainty and Random."""
    from analysis.sweeps.gridworld import GridSweepConfig, run_gridworld_sweep

    config = GridSweepConfig(map_name=map_name, episodes=episodes, seed=seed, expert=expert, beta=beta)
    run_gridworld_sweep(config, out=out, plot=plot, compute=compute_for(workers, scheduler, cache), every=every)


def parse_grids(specs: list[str]) -> dict[str, tuple[float, ...]]:
    """``method=v1,v2,...`` options into a grid per method; ``method=`` gives it an empty grid (left out)."""
    grids = {}
    for spec in specs:
        method, equals, values = spec.partition("=")
        if not equals or not method.strip():
            raise typer.BadParameter(f"expected METHOD=V1,V2,... got {spec!r}")
        try:
            grids[method.strip()] = tuple(float(v) for v in values.split(",")) if values.strip() else ()
        except ValueError as exc:
            raise typer.BadParameter(f"expected numbers in {spec!r}") from exc
    return grids


@sweep_app.command("driving")
def sweep_driving(
    out: SweepCsv,
    plot: SweepPlot = None,
    episodes: Annotated[int, typer.Option(help="Evaluation episodes per point.")] = 50,
    hypotheses: Annotated[int, typer.Option(help="Tasks in the robot's library.")] = 100,
    seed: Annotated[int, typer.Option(help="Seed of evaluation tasks, traffic, expert and strategies.")] = 0,
    library_seed: LibrarySeed = 1,
    beta: ExpertBeta = 10.0,
    duration: Annotated[int, typer.Option(help="Episode length [s].")] = 40,
    grid: SweepGrids = None,
    model_dir: Annotated[Path | None, typer.Option(help="Folder of the network (default: the shipped one).")] = None,
    expert: DrivingExpert = ExpertKind.q,
    teacher: TeacherOption = "",
    safety_steps: Annotated[
        int,
        typer.Option(
            help="Policy steps the robot's safety filter looks ahead before executing an action (0: off, as the"
            " paper's robot; backend.envs.safety)."
        ),
    ] = 0,
    workers: Workers = 0,
    scheduler: Scheduler = None,
    cache: Cache = True,
) -> None:
    """The paper's driving simulation: EVOI, Uncertainty and Random with a simulated Boltzmann expert."""
    from analysis.sweeps.driving import PAPER_DRIVING_GRIDS, DrivingSweepConfig, expert_config, run_driving_sweep
    from analysis.teacher import parse_teacher
    from models.driving.artifact import PRETRAINED_DIR

    try:
        simulated = expert_config(expert.value, parse_teacher(teacher) if teacher else None)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--teacher") from exc

    config = DrivingSweepConfig(
        episodes=episodes,
        n_hypotheses=hypotheses,
        library_seed=library_seed,
        seed=seed,
        beta=beta,
        duration=duration,
        model_dir=model_dir or PRETRAINED_DIR,
        safety_steps=safety_steps,
        **simulated,
    )
    grids = {**PAPER_DRIVING_GRIDS, **parse_grids(grid or [])}
    run_driving_sweep(config, grids, out=out, plot=plot, compute=compute_for(workers, scheduler, cache))


@sweep_app.command("pushing")
def sweep_pushing(
    out: SweepCsv,
    plot: SweepPlot = None,
    episodes: Annotated[int, typer.Option(help="Evaluation episodes per point.")] = 100,
    hypotheses: Annotated[int, typer.Option(help="Goals in the robot's library.")] = 32,
    pairs: Annotated[int, typer.Option(help="M, candidate pairs sampled per decision (the original used 200).")] = 32,
    seed: Annotated[int, typer.Option(help="Seed of goals, starts, expert and strategies.")] = 0,
    library_seed: LibrarySeed = 1,
    beta: ExpertBeta = 10.0,
    grid: SweepGrids = None,
    model_dir: Annotated[
        Path | None, typer.Option(help="Folder of the actor-critic (default: the shipped one).")
    ] = None,
    workers: Workers = 0,
    scheduler: Scheduler = None,
    cache: Cache = True,
) -> None:
    """The paper's block-pushing simulation: continuous EVOI, Uncertainty and Random, Boltzmann expert."""
    from analysis.sweeps.pushing import PAPER_PUSHING_GRIDS, PushingSweepConfig, run_pushing_sweep
    from models.pushing.artifact import PRETRAINED_DIR

    config = PushingSweepConfig(
        episodes=episodes,
        n_hypotheses=hypotheses,
        n_pairs=pairs,
        library_seed=library_seed,
        seed=seed,
        beta=beta,
        model_dir=model_dir or PRETRAINED_DIR,
    )
    grids = {**PAPER_PUSHING_GRIDS, **parse_grids(grid or [])}
    run_pushing_sweep(config, grids, out=out, plot=plot, compute=compute_for(workers, scheduler, cache))


@demo_app.command("gridworld")
def demo_gridworld(
    episodes: Annotated[int, typer.Option(help="Episodes per method.")] = 100,
    seed: Annotated[int, typer.Option(help="Seed of the goal and answer randomness.")] = 0,
) -> None:
    """Run each method at the paper's setting on every GridWorld variant and print a table."""
    from analysis.sweeps.gridworld import run_gridworld_demo

    run_gridworld_demo(episodes=episodes, seed=seed)


@train_app.command("driving")
def train_driving(
    steps: Annotated[
        int, typer.Option(help="Total environment steps of the run (a resume continues to it).")
    ] = 200_000,
    n_envs: Annotated[int, typer.Option(help="Parallel environments.")] = 1,
    seed: Annotated[int, typer.Option(help="Seed of initialisation, exploration and traffic.")] = 0,
    checkpoint_dir: Annotated[Path, typer.Option(help="Checkpoint folder.")] = Path("models/checkpoints/driving"),
    checkpoint_every: Annotated[int, typer.Option(help="Environment steps between checkpoints.")] = 10_000,
    prior: Annotated[
        str, typer.Option(help="Task prior omega is drawn from (backend.envs.tasks.PRIORS); a resume keeps it.")
    ] = DEFAULT_PRIOR.name,
    resume: Annotated[bool, typer.Option(help="Continue from the checkpoint in --checkpoint-dir.")] = False,
    export_dir: Annotated[
        Path | None, typer.Option(help="Write the trained network and its manifest here at the end.")
    ] = None,
    hyper: Annotated[
        str, typer.Option(help="Hyperparameter set: paper (the robot's library) or people (the people model).")
    ] = "paper",
) -> None:
    """Train the task-conditioned driving DQN, checkpointing as it goes."""
    from models.driving.train import HYPERPARAMETER_SETS, TrainConfig, export_checkpoint, train

    if hyper not in HYPERPARAMETER_SETS:
        raise typer.BadParameter(
            f"unknown set {hyper!r}; one of {', '.join(HYPERPARAMETER_SETS)}", param_hint="--hyper"
        )

    config = TrainConfig(
        total_steps=steps,
        n_envs=n_envs,
        seed=seed,
        checkpoint_dir=checkpoint_dir,
        checkpoint_every=checkpoint_every,
        task_prior=prior,
        resume=resume,
        hyper=HYPERPARAMETER_SETS[hyper],
    )
    train(config)
    if export_dir is not None:
        role: Role = "people" if hyper == "people" else "robot"
        typer.echo(f"wrote {export_checkpoint(checkpoint_dir, export_dir, role)}")


@train_app.command("pushing")
def train_pushing(
    steps: Annotated[
        int, typer.Option(help="Total environment steps of the run (a resume continues to it).")
    ] = 150_000,
    seed: Annotated[int, typer.Option(help="Seed of initialisation, exploration and episodes.")] = 0,
    checkpoint_dir: Annotated[Path, typer.Option(help="Checkpoint folder.")] = Path("models/checkpoints/pushing"),
    checkpoint_every: Annotated[int, typer.Option(help="Environment steps between checkpoints.")] = 5_000,
    resume: Annotated[bool, typer.Option(help="Continue from the checkpoint in --checkpoint-dir.")] = False,
    export_dir: Annotated[
        Path | None, typer.Option(help="Write the trained actor-critic and its manifest here at the end.")
    ] = None,
) -> None:
    """Train the goal-conditioned pushing SAC (256 x 256, hindsight relabelling), checkpointing as it goes."""
    from models.pushing.artifact import export_checkpoint
    from models.pushing.train import TrainConfig, train

    config = TrainConfig(
        total_steps=steps, seed=seed, checkpoint_dir=checkpoint_dir, checkpoint_every=checkpoint_every, resume=resume
    )
    train(config)
    if export_dir is not None:
        typer.echo(f"wrote {export_checkpoint(checkpoint_dir, export_dir)}")


@evaluate_app.command("pushing")
def evaluate_pushing(
    episodes: Annotated[int, typer.Option(help="Held-out goals (one episode each).")] = 500,
    model_dir: Annotated[
        Path | None, typer.Option(help="Folder of the actor-critic (default: the shipped one).")
    ] = None,
    write_manifest: Annotated[bool, typer.Option(help="Store the figures in the model's manifest.")] = False,
) -> None:
    """Success rate of the actor given the true goal, on held-out goals and starts."""
    from models.pushing.artifact import PRETRAINED_DIR, load_network, write_evaluation
    from models.pushing.evaluate import evaluate

    directory = model_dir or PRETRAINED_DIR
    result = evaluate(load_network(directory), episodes).as_dict()
    if write_manifest:
        write_evaluation(directory, result)
    typer.echo(result)


@evaluate_app.command("driving")
def evaluate_driving(
    out: Annotated[Path, typer.Option(help="Folder for per_task.csv, specificity.npy/png, summary.json.")] = Path(
        "analysis/results/driving/evaluation"
    ),
    tasks: Annotated[int, typer.Option(help="Held-out tasks.")] = 200,
    episodes_per_task: Annotated[int, typer.Option(help="Episodes per task (shared traffic seeds).")] = 2,
    task_seed: Annotated[int, typer.Option(help="Seed of the held-out tasks.")] = 2024,
    duration: Annotated[int, typer.Option(help="Episode length [s].")] = 40,
    model_dir: Annotated[Path | None, typer.Option(help="Folder of the network (default: the shipped one).")] = None,
    write_manifest: Annotated[bool, typer.Option(help="Store the figures in the model's manifest.")] = False,
    role: Annotated[
        NetworkRole, typer.Option(help="The role the network's manifest must give it (people: the people model).")
    ] = NetworkRole.robot,
    workers: Workers = 0,
    scheduler: Scheduler = None,
    cache: Cache = True,
) -> None:
    """Greedy task-conditioned policy on held-out tasks: return, crashes, adherence, task specificity."""
    from models.driving.artifact import PRETRAINED_DIR
    from models.driving.evaluate import EvaluationConfig, evaluate, write_evaluation

    directory = model_dir or PRETRAINED_DIR
    config = EvaluationConfig(
        n_tasks=tasks,
        episodes_per_task=episodes_per_task,
        task_seed=task_seed,
        duration=duration,
        model_dir=directory,
        role=role.value,
    )
    summary, matrix, rows = evaluate(config, compute_for(workers, scheduler, cache))
    write_evaluation(summary, matrix, rows, out, manifest_dir=directory if write_manifest else None)
    typer.echo(summary)


def parse_bracket(text: str) -> tuple[float, float] | None:
    """``--bracket LOW,HIGH`` as two floats (None when not given)."""
    if not text:
        return None
    try:
        low, high = (float(part) for part in text.split(","))
    except ValueError as exc:
        raise typer.BadParameter(f"expected LOW,HIGH, got {text!r}", param_hint="--bracket") from exc
    return low, high


def calibrate(
    protocol: Annotated[Path, typer.Option(help="Protocol YAML whose condition parameters are rewritten.")],
    target_queries: Annotated[float, typer.Option(help="Queries per episode every method should ask.")],
    episodes: Annotated[int, typer.Option(help="Simulated drives (with --blocks: blocks) per tried value.")] = 10,
    iterations: Annotated[int, typer.Option(help="Most bisection steps per condition.")] = 14,
    tolerance: Annotated[
        float, typer.Option(help="Stop a condition's bisection within this fraction of the target.")
    ] = 0.1,
    condition: Annotated[
        list[str] | None, typer.Option(help="Calibrate only this condition id (repeatable; default: all).")
    ] = None,
    hypotheses: Annotated[
        int, typer.Option(help="Tasks in the robot's library (0 = the protocol's hypotheses.count).")
    ] = 0,
    seed: Annotated[int, typer.Option(help="Seed of the simulated participants and traffic.")] = 0,
    model_dir: Annotated[Path | None, typer.Option(help="Folder of the network (default: the shipped one).")] = None,
    expert: DrivingExpert = ExpertKind.bot,
    blocks: Annotated[
        bool,
        typer.Option(
            help="Simulate whole blocks (the default where blocks hold several drives): each of the --episodes "
            "participants drives the condition's per_condition drives on its seeds, the belief carried from drive "
            "to drive, as in the study. --no-blocks simulates drive by drive from the prior.",
        ),
    ] = True,
    teacher: TeacherOption = "",
    bracket: Annotated[
        str,
        typer.Option(
            help="Search only between LOW,HIGH (e.g. '0.04,0.16' to recalibrate near a known value); "
            "default: the method's whole range.",
        ),
    ] = "",
    dry_run: Annotated[bool, typer.Option(help="Print the parameters without writing the file.")] = False,
    workers: Annotated[int, typer.Option(help="Worker processes, one condition each (0 = one per core).")] = 0,
    scheduler: Scheduler = None,
    cache: Cache = True,
) -> None:
    """Find, by simulation, each condition's parameter so that it asks about Q questions per drive."""
    from analysis.calibrate import StudyCondition, calibrate_study, check_bracket
    from analysis.sweeps.driving import DrivingSweepConfig, expert_config
    from analysis.teacher import parse_teacher
    from backend.server.protocol.edit import set_condition_parameter
    from backend.server.protocol.loader import load_protocol
    from models.driving.artifact import PRETRAINED_DIR

    loaded = load_protocol(protocol)
    library = loaded.protocol.hypotheses
    try:
        simulated = expert_config(expert.value, parse_teacher(teacher) if teacher else None)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--teacher") from exc
    simulation = DrivingSweepConfig(  # the protocol's own hypothesis library, as the server draws it
        episodes=episodes,
        n_hypotheses=hypotheses or library.count,
        library_seed=library.seed,
        seed=seed,
        duration=int(loaded.protocol.episodes.duration_s),
        model_dir=model_dir or PRETRAINED_DIR,
        scenario_order=loaded.protocol.episodes.order,
        order_seed=loaded.protocol.episodes.order_seed,
        safety_steps=loaded.protocol.episodes.safety_filter_steps,
        **simulated,
    )
    every = loaded.protocol.conditions
    unknown = sorted(set(condition or []) - {c.id for c in every})
    if unknown:
        raise typer.BadParameter(f"no condition {', '.join(unknown)} in {protocol}", param_hint="--condition")
    chosen = [(index, c) for index, c in enumerate(every) if not condition or c.id in condition]
    block = loaded.protocol.episodes.per_condition if blocks else 1
    if block > 1:
        typer.echo(f"simulating whole blocks: {episodes} participants x {block} drives per condition, belief carried")
    else:
        typer.echo(f"simulating {episodes} drives per tried value, each from the prior")
    typer.echo(f"teacher: {simulation.teacher.describe()} (true tasks: {simulation.tasks})")
    steps = simulation.safety_steps
    typer.echo(f"safety filter: {f'{steps} policy steps ahead' if steps else 'off'} (the protocol's)")
    search = parse_bracket(bracket)
    if search is not None:
        for _, cond in chosen:
            try:
                check_bracket(cond.method, search)
            except ValueError as exc:
                raise typer.BadParameter(str(exc), param_hint="--bracket") from exc
        typer.echo(f"searching between {search[0]:g} and {search[1]:g}")
    study = [StudyCondition(c.id, c.method, c.beta, tuple(loaded.protocol.seeds_for(i)), i) for i, c in chosen]
    compute = compute_for(workers, scheduler, cache)
    results = calibrate_study(study, simulation, target_queries, iterations, tolerance, block, compute, search)
    text = loaded.text
    for (index, cond), result in zip(chosen, results, strict=True):
        (key,) = cond.parameters
        positions = ", ".join(f"{q:.1f}" for q in result.by_position)
        typer.echo(
            f"{cond.id}: {cond.method} {key} = {result.parameter:.6g} -> {result.mean_queries:.2f} queries per drive"
            + (f" (by drive position: {positions})" if block > 1 else "")
        )
        text = set_condition_parameter(text, index, key, result.parameter)
    if not dry_run:
        protocol.write_text(text)
        typer.echo(f"wrote {protocol}")


def robustness(
    protocol: Annotated[Path, typer.Option(help="Calibrated protocol: its conditions, library and seeds.")],
    out: Annotated[Path, typer.Option(help="Folder for robustness.csv, differences.csv and robustness.png.")],
    participants: Annotated[int, typer.Option(help="Simulated participants (blocks) per cell.")] = 8,
    seed: Annotated[int, typer.Option(help="Seed of the participants, traffic, answers and bootstrap.")] = 0,
    model_dir: Annotated[Path | None, typer.Option(help="Folder of the network (default: the shipped one).")] = None,
    workers: Workers = 0,
    scheduler: Scheduler = None,
    cache: Cache = True,
) -> None:
    """Each condition at its calibrated parameter, answered by teachers at 1/2, 1 and 2 times the robot's beta
    with mistake rates 0, 0.1 and 0.2, on the same drives (analysis.robustness)."""
    from analysis.robustness import (
        Condition,
        method_differences,
        plot_robustness,
        robustness_table,
        run_grid,
        teacher_grid,
    )
    from analysis.sweeps.driving import DrivingSweepConfig, expert_config
    from backend.server.protocol.loader import load_protocol
    from models.driving.artifact import PRETRAINED_DIR

    loaded = load_protocol(protocol).protocol
    seeds = {tuple(loaded.seeds_for(index)) for index in range(len(loaded.conditions))}
    betas = {c.beta for c in loaded.conditions}
    if len(seeds) != 1 or len(betas) != 1:
        raise typer.BadParameter("the conditions must share their seeds and beta (drives are compared pairwise)")
    ((scenario_seeds,), (robot_beta,)) = (seeds, betas)
    block = loaded.episodes.per_condition
    simulation = DrivingSweepConfig(
        episodes=participants * block,
        n_hypotheses=loaded.hypotheses.count,
        library_seed=loaded.hypotheses.seed,
        seed=seed,
        beta=robot_beta,
        duration=int(loaded.episodes.duration_s),
        model_dir=model_dir or PRETRAINED_DIR,
        block_size=block,
        scenario_seeds=scenario_seeds,
        # every cell drives the first condition's orders, so that all cells share their drives
        scenario_order=loaded.episodes.order,
        order_seed=loaded.episodes.order_seed,
        safety_steps=loaded.episodes.safety_filter_steps,
        **expert_config("bot"),
    )
    conditions = [Condition(c.method, c.parameter) for c in loaded.conditions]
    compute = compute_for(workers, scheduler, cache)
    grid = run_grid(simulation, conditions, teacher_grid(robot_beta), compute=compute)
    table = robustness_table(grid, seed=seed)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "robustness.csv", index=False, float_format="%.6g")
    if any(c.method == "evoi" for c in conditions):
        method_differences(grid, "evoi", seed=seed).to_csv(out / "differences.csv", index=False, float_format="%.6g")
    plot_robustness(table, out / "robustness.png")
    typer.echo(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    typer.echo(f"wrote {out / 'robustness.csv'}, {out / 'differences.csv'} and {out / 'robustness.png'}")


def power(
    protocol: Annotated[Path, typer.Option(help="Calibrated protocol: its conditions, library, seeds and order.")],
    n: Annotated[str, typer.Option("--n", help="Study sizes to try, comma-separated.")] = "10,15,20,30,40",
    replicates: Annotated[int, typer.Option(help="Studies drawn from the pool per size.")] = 200,
    pool: Annotated[int, typer.Option(help="Simulated participants in the pool (cached and reused).")] = 40,
    teacher: TeacherOption = "beta=5,mistake=0.1",
    seed: Annotated[int, typer.Option(help="Seed of the pool's participants and of the drawn studies.")] = 0,
    out: Annotated[Path, typer.Option(help="Folder for power.csv, recommended.csv, the plots and summary.md.")] = Path(
        "var/power/result"
    ),
    cache_dir: Annotated[Path, typer.Option(help="Where simulated pools are kept for reuse.")] = Path("var/power"),
    model_dir: Annotated[Path | None, typer.Option(help="Folder of the network (default: the shipped one).")] = None,
    workers: Workers = 0,
    scheduler: Scheduler = None,
    cache: Cache = True,
) -> None:
    """How many participants the protocol needs: the power of its Table I tests by simulation (analysis.power)."""
    from analysis.power import PowerCondition, cached_pool, pool_key, power_table, simulate_pool, write_power
    from analysis.sweeps.driving import DrivingSweepConfig, expert_config
    from analysis.teacher import parse_teacher
    from backend.envs.scenarios import design_rows
    from backend.server.protocol.loader import load_protocol
    from models.driving.artifact import PRETRAINED_DIR, read_manifest

    loaded = load_protocol(protocol)
    study = loaded.protocol
    try:
        simulated = expert_config("bot", parse_teacher(teacher) if teacher else None)
        sizes = [int(v) for v in n.split(",")]
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    directory = model_dir or PRETRAINED_DIR
    simulation = DrivingSweepConfig(
        n_hypotheses=study.hypotheses.count,
        library_seed=study.hypotheses.seed,
        seed=seed,
        duration=int(study.episodes.duration_s),
        model_dir=directory,
        scenario_order=study.episodes.order,
        order_seed=study.episodes.order_seed,
        safety_steps=study.episodes.safety_filter_steps,
        **simulated,
    )
    conditions = [
        PowerCondition(c.id, c.method, c.parameter, c.beta, tuple(study.seeds_for(i)), i)
        for i, c in enumerate(study.conditions)
    ]
    block = study.episodes.per_condition
    rows = design_rows(len(conditions[0].seeds), study.episodes.order)
    key = pool_key(
        protocol=loaded.sha256,
        teacher=simulation.teacher,
        pool=pool,
        seed=seed,
        model=read_manifest(directory)["sha256"],
    )
    path = cache_dir / f"pool-{study.slug}-{key}.csv"
    typer.echo(f"pool: {pool} participants x {len(conditions)} blocks of {block} drives ({path})")
    typer.echo(f"teacher: {simulation.teacher.describe()}")
    compute = compute_for(workers, scheduler, cache)
    people = cached_pool(path, lambda: simulate_pool(simulation, conditions, pool, block, rows, compute))
    ids = [c.id for c in conditions]
    table = power_table(people, ids, sizes, replicates, seed=seed, compute=replace(compute, workers=workers or 1))
    summary = write_power(
        table, out, protocol=protocol.name, teacher=simulation.teacher.describe(), pool=pool, replicates=replicates
    )
    typer.echo(summary)
    typer.echo(f"wrote {out}")


def compare(
    episodes: Annotated[
        list[Path],
        typer.Option(
            help="A sweep's per-episode table (the *_episodes.csv beside its CSV); repeat it to pool runs of the same"
            " points with other seeds."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Folder for compare.csv, differences.csv, crashes.csv and summary.md.")],
    budgets: Annotated[
        str,
        typer.Option(
            help="Questions per episode to compare at, comma-separated (default: four up to the "
            "largest every method reaches)."
        ),
    ] = "",
    seed: Annotated[int, typer.Option(help="Seed of the bootstrap.")] = 0,
) -> None:
    """EVOI against each baseline at matched numbers of questions, and each method's share of the gap between
    never asking and knowing the task, with 95% BCa bootstrap intervals over episodes (analysis.compare)."""
    from analysis.compare import pool_episodes, read_episodes, write_comparison

    chosen = [float(b) for b in budgets.split(",")] if budgets else None
    try:
        summary = write_comparison(pool_episodes([read_episodes(path) for path in episodes]), out, chosen, seed)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--episodes") from exc
    typer.echo(summary)
    typer.echo(f"wrote {out}")


def bench(
    name: Annotated[str | None, typer.Argument(help="One benchmark to run (default: all).")] = None,
    out_dir: Annotated[Path, typer.Option(help="Folder for the JSON results.")] = Path("var/bench"),
) -> None:
    """Run benchmarks against their same-run baselines; print tables and write var/bench/<name>.json."""
    from backend.bench import run_benchmarks

    run_benchmarks(name, out_dir)
