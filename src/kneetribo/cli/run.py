"""``kneetribo run [STUDY.toml]`` — the whole chain for a study, as tasks on Dask."""

from __future__ import annotations

from pathlib import Path

import click

from kneetribo.cli.options import (
    CONTACT_FLAGS,
    TRANSIENT_FLAGS,
    chain_options,
    load_chain_study,
    pop_chain_values,
    scheduler_options,
)
from kneetribo.errors import InputError

#: The chain parameters ``run`` takes; they override the study file's values.
_FLAGS = CONTACT_FLAGS + TRANSIENT_FLAGS + ("--minimum-load", "--cutoff-hz")


@click.command("run")
@click.argument(
    "study_argument",
    metavar="[STUDY_FILE]",
    required=False,
    type=click.Path(dir_okay=False, path_type=Path),
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("kneetribo-results"),
    show_default=True,
    help="Results folder (study.nc, figures/, report.html, tasks/).",
)
@chain_options(*_FLAGS)
@scheduler_options
@click.option("--progress/--no-progress", default=True, show_default=True)
@click.option("--check", is_flag=True, help="Only validate the study file and list its tasks.")
def run(study_argument, out_dir, scheduler, workers, progress, check, **kwargs) -> None:
    """Run a study: gait trials → knee loads → compartment loads and velocities → mixed EHL.

    STUDY_FILE (or --study FILE) is the study TOML. Without it the built-in example
    study runs (DM treadmill, 3 right-knee cycles; subject01; knee-healthy; stage 1 on DM.osim).
    The parameter flags override the study's values (recorded as comments at the end of
    the dataset's study_toml). Finished tasks are kept in OUT/tasks/ and a rerun skips
    them, so an interrupted run resumes where it stopped.
    """
    from kneetribo.study.config import example_study_path
    from kneetribo.study.runner import plan_msk_tasks, run_study

    option_file = kwargs.pop("study_file")
    if option_file is not None and study_argument is not None:
        raise InputError("give the study as STUDY_FILE or as --study FILE, not both")
    study_file = option_file or study_argument or example_study_path()
    study = load_chain_study(study_file, pop_chain_values(kwargs, _FLAGS))
    if check:
        problems = study.check_inputs()
        if problems:
            for line in problems:
                click.echo(f"kneetribo: error: {line}", err=True)
            raise SystemExit(2)
        tasks = plan_msk_tasks(study, out_dir.resolve())
        click.echo(
            f"{study.path}: valid; {len(study.config.subjects)} subject(s), "
            f"{len(tasks)} stage-1 task(s)"
        )
        for task in tasks:
            click.echo(f"  {task.task_id}")
        return
    result = run_study(study, out_dir, scheduler=scheduler, n_workers=workers, progress=progress)
    if result.dataset_path is not None:
        click.echo(f"dataset: {result.dataset_path}")
    if result.report_path is not None:
        click.echo(f"report:  {result.report_path}")
    if result.failures:
        click.echo(
            f"{len(result.failures)} task(s) failed; see {out_dir / 'failures.json'}", err=True
        )
        raise SystemExit(1)
