"""Commands ``run`` (the whole pipeline over a study folder), ``demo`` (the same on a synthetic study)
and ``report`` (a run's report rebuilt from its stored results).

Thin wrappers over :func:`synergysim.study.run_study`; heavy modules are imported inside the
commands so ``synergysim --help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path

import click

from synergysim.cli._output import emit_json, parse_float_list
from synergysim.errors import InputError
from synergysim.evolve import SOLVERS

#: Demo study size (issue 6: 3 subjects x 4 angles x 6 trials unless told otherwise).
DEMO_SUBJECTS = 3
DEMO_ANGLES = "0,20,60,90"
DEMO_TRIALS = 6


def _execution_options(command):
    command = click.option("--verbose", "-v", is_flag=True,
                           help="One line per unit on stderr (recording, trial, ...: cached, computed or failed).")(command)
    command = click.option("--quiet", "-q", is_flag=True, help="Only errors on stderr (no progress, no warnings).")(command)
    command = click.option("--resume", is_flag=True, help="Reuse finished units cached in OUT (redo nothing finished).")(command)
    command = click.option(
        "--scheduler", metavar="ADDRESS", default=None,
        help="Address of a running Dask distributed scheduler (e.g. tcp://10.0.0.1:8786) to run the units on.",
    )(command)
    command = click.option(
        "--workers", type=click.IntRange(min=1), default=None,
        help="Start a local Dask cluster of N worker processes (loopback only). Default: serial in-process.",
    )(command)
    return command


@click.command("run")
@click.argument("study", type=click.Path(path_type=Path))
@click.option("--out", "-o", "out", type=click.Path(path_type=Path), required=True, help="Output folder (tables, figures, report.html).")
@click.option("--config", "config_path", type=click.Path(path_type=Path), default=None, help="TOML file with the parameters of every stage (defaults for the rest).")
@click.option("--method", type=click.Choice(["paper", "standard"]), default=None, help="EMG activation method (overrides the config).")
@click.option("--solver", type=click.Choice(SOLVERS), default=None,
              help="Solver of the evolved patterns: the paper's GA, CMA-ES, static optimisation, the solution space (overrides the config).")
@click.option("--reference", "reference_muscle", metavar="MUSCLE", default=None,
              help="The paper's method: normalise to this muscle instead of RF (e.g. VL, for a study without RF) "
                   "([activations] reference_muscle).")
@click.option("--no-clip", is_flag=True, default=False,
              help="Keep ratios above 1: a subject whose largest ratio exceeds 1 has all its activations divided by "
                   "it instead of clipped ([activations] clip = false).")
@click.option("--subject", "subjects", metavar="NAME|TABLE", default=None,
              help="The subject of the recordings, over their path's participant folder: one NAME for all, or a "
                   "TABLE file for the files it names (CSV with the columns file, subject; or TOML file = "
                   "\"subject\"); groups recordings whose path names no participant ([reading] subjects).")
@click.option("--sheet", default=None, help="Excel workbooks: read only this sheet (name or 1-based position); without it "
                                           "every sheet is a recording, file.xlsx[Sheet] ([reading] sheet).")
@click.option("--columns", default=None, metavar="NAMES",
              help='Names of the columns of headerless sheets or CSV files, e.g. "VL,BF,TA,MG" ([reading] columns).')
@click.option("--rate", "rate_hz", type=float, default=None,
              help="EMG sampling rate in Hz of files without a time column ([reading] rate_hz).")
@_execution_options
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary (paths, counts, exit code) on stdout.")
def run_command(study, out, config_path, method, solver, reference_muscle, no_clip, subjects, sheet, columns, rate_hz,
                workers, scheduler, resume, quiet, verbose, as_json):
    """Run the whole pipeline over the STUDY folder and write tables, figures and OUT/report.html.

    Exit code 0 when every recording was analysed, 3 when some failed (listed in the failures
    table and the report), 2 when the study itself is unusable (no readable recording, bad config)
    or OUT cannot be written (one line naming the path and the cause; --resume carries on later).
    """
    from synergysim.study.stages import subjects_option

    try:  # a table file is read here, so its errors come before the run
        subjects = subjects_option(subjects)
    except InputError as error:
        raise InputError("--subject" if error.source == "[reading] subjects" else error.source, error.reason) from None
    reading = {"subjects": subjects, "sheet": sheet, "columns": columns, "rate_hz": rate_hz}
    activations = {"reference_muscle": reference_muscle, "clip": False if no_clip else None}
    config = _load_config(config_path, _overrides(method=method, solver=solver, reading=reading,
                                                  activations=activations))
    result = _run(study, config, out=out, workers=workers, scheduler=scheduler, resume=resume, quiet=quiet,
                  verbose=verbose)
    _finish(result, as_json)
    return result.exit_code


#: ``[section] key`` -> the option of ``run``/``demo`` that sets it (an error names what was typed).
OPTION_OF_KEY = {"[activations] method": "--method", "[evolve] solver": "--solver",
                 "[activations] reference_muscle": "--reference", "[activations] clip": "--no-clip",
                 "[reading] subjects": "--subject", "[reading] sheet": "--sheet", "[reading] columns": "--columns",
                 "[reading] rate_hz": "--rate", "[trials] n_trials": "--trials"}


def _load_config(config_path, overrides: dict) -> dict:
    """The run's configuration, checked against :mod:`synergysim.schema` before the study is read
    or OUT written: a bad value in the file names the file and ``[section] key``; one given as an
    option names the option."""
    from synergysim.study import load_config
    from synergysim.study.config import check_config

    try:
        return check_config(load_config(config_path, overrides=overrides), source=config_path or "options")
    except InputError as error:
        if error.source == "options":
            option = next((name for key, name in OPTION_OF_KEY.items() if error.reason.startswith(key)), None)
            if option is not None:
                raise InputError(option, error.reason) from None
        raise


#: Parameters of :func:`run_study` given here as options (the library's errors name the parameter).
OPTION_OF_PARAMETER = {"workers": "--workers", "scheduler": "--scheduler"}


def _run(study, config, *, out, workers, scheduler, resume, quiet, verbose):
    """The run, its progress on stderr: a live bar per stage on a terminal, else one line per stage;
    one line per unit with --verbose; only errors with --quiet."""
    from synergysim.study import run_study

    if quiet and verbose:
        raise InputError("--quiet", "give either --quiet (only errors) or --verbose (one line per unit), not both")
    try:
        return run_study(study, config, out=out, workers=workers, scheduler=scheduler, resume=resume,
                         progress="quiet" if quiet else "plain" if verbose else "auto")
    except InputError as error:
        if error.source in OPTION_OF_PARAMETER:
            raise InputError(OPTION_OF_PARAMETER[error.source], error.reason) from None
        raise


def _overrides(*, method, solver, reading=None, activations=None) -> dict:
    overrides: dict = {}
    for section, options in (("reading", reading), ("activations", activations)):
        for key, value in (options or {}).items():
            if value is not None:
                overrides.setdefault(section, {})[key] = value
    if method is not None:
        overrides.setdefault("activations", {})["method"] = method
    if solver is not None:
        overrides.setdefault("evolve", {})["solver"] = solver
    return overrides


def _finish(result, as_json: bool) -> None:
    summary = result.summary()
    for key in ("out", "report"):  # absolute, so the path can be opened from anywhere
        if summary[key] is not None:
            summary[key] = str(Path(summary[key]).absolute())
    if as_json:
        emit_json(summary)
        return
    click.echo(f"report: {summary['report']}")
    if result.failures is not None and len(result.failures):
        failures = result.failures
        files = failures["file"].nunique() if "file" in failures else len(failures)
        parts = f" ({len(failures)} failures)" if len(failures) != files else ""
        click.echo(f"{files} recording(s) failed{parts}; see the failures table and the report", err=True)


@click.command("demo")
@click.option("--out", "-o", "out", type=click.Path(path_type=Path), default=Path("synergysim-demo"), show_default=True, help="Folder for the synthetic study and the results.")
@click.option("--subjects", type=click.IntRange(min=1), default=DEMO_SUBJECTS, show_default=True, help="Number of synthetic subjects.")
@click.option("--angles", default=DEMO_ANGLES, show_default=True, help="Knee flexion angles in degrees, comma-separated.")
@click.option("--trials", type=click.IntRange(min=1), default=DEMO_TRIALS, show_default=True, help="Contractions per recording.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the synthetic study.")
@click.option("--config", "config_path", type=click.Path(path_type=Path), default=None, help="TOML file with the parameters of every stage.")
@click.option("--generate-only", is_flag=True, help="Only write the synthetic study; do not run the pipeline.")
@_execution_options
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
def demo_command(out, subjects, angles, trials, seed, config_path, generate_only, workers, scheduler, resume, quiet, verbose,
                 as_json):
    """Generate the synthetic study (with its ground truth) in OUT/study, run the pipeline, print the report's path.

    The study follows the paper's protocol (Feldotto et al. 2022): per subject and knee angle one
    recording of 7 muscles with isometric contractions separated by rests.
    """
    from synergysim.study.demo import generate_demo_study

    angle_values = parse_float_list(angles, "--angles")
    config = _load_config(config_path, {"trials": {"n_trials": trials}})  # checked before OUT is written
    study_dir, truth = generate_demo_study(out, subjects=subjects, angles=angle_values, trials=trials, seed=seed)
    n_files = len(truth.get("recordings", []))
    if generate_only:
        if as_json:
            emit_json({"study": str(study_dir), "recordings": n_files, "ground_truth": str(study_dir / "ground_truth.json")})
        else:
            click.echo(f"wrote synthetic study: {study_dir} ({n_files} recordings, "
                       f"{subjects} subjects x {len(angle_values)} angles x {trials} trials)")
            click.echo(f"ground truth: {study_dir / 'ground_truth.json'}")
        return 0
    if not quiet:
        click.echo(f"wrote synthetic study: {study_dir} ({n_files} recordings)", err=True)
    result = _run(study_dir, config, out=Path(out) / "results", workers=workers, scheduler=scheduler, resume=resume,
                  quiet=quiet, verbose=verbose)
    _finish(result, as_json)
    return result.exit_code


@click.command("report")
@click.argument("out", type=click.Path(path_type=Path))
@click.option("--figures", "figure_format", type=click.Choice(["png", "svg"]), default=None,
              help="Also draw every figure with matplotlib into OUT/figures/ as PNG or SVG files (for papers); "
                   "the page's own figures are drawn by the browser either way.")
@click.option("--dpi", type=click.IntRange(10, 600), default=None, help="Resolution of --figures (default the run's [report] dpi).")
@click.option("--json", "as_json", is_flag=True, help="Print the report's path (and the figure files) as JSON on stdout.")
def report_command(out, figure_format, dpi, as_json):
    """Rebuild OUT/report.html from what a run stored in OUT (tables, figures/, provenance.json),
    recomputing nothing: neither the study folder nor OpenSim is needed.

    Exit code 2 (one line) when OUT is not the folder of a finished run or the report cannot be written.
    """
    from synergysim.report import check_run_folder, rebuild_report

    if dpi is not None and figure_format is None:
        raise InputError("--dpi", "sets the resolution of --figures; give --figures png or svg too")
    files = []
    try:
        if figure_format is not None:
            from synergysim.report.figures import write_figures

            files = sorted(str(Path(p).absolute()) for p in write_figures(check_run_folder(out), figure_format, dpi=dpi))
        path = rebuild_report(out)
    except OSError as error:
        raise InputError(error.filename or Path(out) / "report.html", f"cannot write: {error.strerror or error}") from None
    path = Path(path).absolute()
    if as_json:
        emit_json({"report": str(path), **({"figures": files} if figure_format else {})})
    else:
        if figure_format is not None:
            click.echo(f"figures: {len(files)} {figure_format.upper()} file(s) in {Path(out).absolute() / 'figures'}")
        click.echo(f"report: {path}")
    return 0


def register(group: click.Group) -> None:
    """Add ``run``, ``demo`` and ``report`` to the ``synergysim`` command group."""
    group.add_command(run_command)
    group.add_command(demo_command)
    group.add_command(report_command)
