"""Command ``calibrate``: each subject's leg calibrated to the dynamometer (or to normative values).

A thin wrapper over :func:`synergysim.study.calibration.calibrate_study`; heavy modules are
imported inside the command so ``synergysim --help`` stays fast.
"""

from __future__ import annotations

import math
from pathlib import Path

import click

from synergysim.cli._output import emit_json
from synergysim.errors import InputError

#: Library parameters and config options -> the command-line option, so an error names what the user typed.
_OPTION_NAMES = {"cv": "--cv", "body_mass_kg": "--body-mass", "[calibration] body_mass_kg": "--body-mass",
                 "sex": "--sex", "torque_nm_per_unit": "--torque-scale", "[model] joint": "--joint",
                 "parameters": "--parameters", "[calibration] normative": "--normative"}
CV_CHOICES = ("leave-one-angle-out", "leave-one-trial-out", "none")
#: ``--parameters`` (the calibration's sets; :data:`synergysim.calibration.fit.PARAMETER_CHOICES`,
#: written out so ``synergysim --help`` imports nothing heavy; a test holds them equal).
PARAMETER_CHOICES = ("auto", "strength+lengths+gains+shape", "strength+lengths+gains", "strength+lengths",
                     "strength+gains+shape", "strength+gains", "strength")


class TorqueScale(click.ParamType):
    """``--torque-scale``: N·m per unit of a torque channel, a finite number other than 0 (negative
    for a flexion-positive channel); ``nan``, ``inf`` or 0 is refused as the option, before any
    file is read."""

    name = "N·m/unit"

    def convert(self, value, param, ctx):
        number = value if isinstance(value, float) else click.FLOAT.convert(value, param, ctx)
        if not math.isfinite(number) or number == 0:
            self.fail(f"{value!r} is not a scale: give a finite number of N·m per file unit other than 0 "
                      "(negative for a flexion-positive channel)", param, ctx)
        return number


#: The type of every ``--torque-scale`` option.
TORQUE_SCALE = TorqueScale()


def folders_to_create(out) -> list[Path]:
    """The folders of ``out``'s path that do not exist yet, ``out`` first (what writing into it creates)."""
    missing, path = [], Path(out).absolute()
    while not path.exists() and path != path.parent:
        missing.append(path)
        path = path.parent
    return missing


def remove_if_empty(folders: list[Path]) -> None:
    """Remove the folders (deepest first) a refused command created and left empty; a folder
    holding anything is kept, and so are the ones above it."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:  # not empty (or gone): what is in it stays
            return


@click.command("calibrate")
@click.argument("study", type=click.Path(path_type=Path))
@click.option("--out", "-o", "out", type=click.Path(path_type=Path), required=True,
              help="Output folder: <subject>.osim, the calibration tables, calibration.json, measured_vs_predicted.png.")
@click.option("--cv", type=click.Choice(CV_CHOICES), default=None,
              help="Cross-validation of each subject's calibration (default: the config's, leave-one-angle-out).")
@click.option("--normative", is_flag=True, default=False,
              help="No dynamometer: fit the maximal torque-angle curve to normative per-kg values (Sarabon et al. 2021).")
@click.option("--body-mass", "body_mass_kg", type=float, default=None,
              help="Body mass (kg) for --normative (default: the config's, else the model's mass).")
@click.option("--sex", type=click.Choice(["male", "female"]), default=None, help="Normative values of men or women.")
@click.option("--method", type=click.Choice(["paper", "standard"]), default=None, help="EMG activation method (overrides the config).")
@click.option("--torque-scale", "torque_nm_per_unit", type=TORQUE_SCALE, default=None,
              help="N·m per unit of a torque channel whose file gives no unit (negative for a flexion-positive channel).")
@click.option("--config", "config_path", type=click.Path(path_type=Path), default=None,
              help="TOML file with the parameters of every stage ([calibration], [reading], [activations], [model] ...).")
@click.option("--joint", default=None, help="The task's joint ([model] joint); on another joint than the knee "
                                            "the groups are by function (agonists, antagonists) and --normative is refused.")
@click.option("--parameters", "parameter_set", type=click.Choice(PARAMETER_CHOICES), default=None,
              help="The parameters fitted ([calibration] parameters): auto (default: the richest set the trials "
                   "support) or a set.")
@click.option("--progress", "show_progress", is_flag=True, help="Progress lines on stderr (recordings read, subjects calibrated).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON document: subjects (parameters, fit, cv) and predictions.")
def calibrate_command(study, out, cv, normative, body_mass_kg, sex, method, torque_nm_per_unit, config_path,
                      joint, parameter_set, show_progress, as_json):
    """Calibrate each subject of STUDY to its measured knee torques and write OUT.

    Per subject: strength scales of the muscle groups the trials load, optimal fibre and tendon
    slack length scales, EMG gains and the shape factor A, as many as the trials support
    (--parameters), fitted within published bounds (scipy least squares on the fast evaluator,
    re-checked with OpenSim), each with its 95 % interval and whether the torques identify it; the
    calibrated model as OUT/<subject>.osim; the fit (R², RMSE in N·m and % of peak) and the
    cross-validation beside the uncalibrated model.
    """
    from synergysim.study import load_config
    from synergysim.study.calibration import calibrate_study

    overrides: dict = {}
    if method is not None:
        overrides.setdefault("activations", {})["method"] = method
    if torque_nm_per_unit is not None:
        overrides.setdefault("reading", {})["torque_nm_per_unit"] = torque_nm_per_unit
    if body_mass_kg is not None:
        overrides.setdefault("calibration", {})["body_mass_kg"] = body_mass_kg
    if sex is not None:
        overrides.setdefault("calibration", {})["sex"] = sex
    if joint is not None:
        overrides.setdefault("model", {})["joint"] = joint
    if parameter_set is not None:
        overrides.setdefault("calibration", {})["parameters"] = parameter_set
    created = folders_to_create(out)
    try:
        config = load_config(config_path, overrides=overrides)
        document = calibrate_study(study, config, out=out, cv=cv, normative=True if normative else None,
                                   progress="plain" if show_progress else "none")
    except InputError as error:
        remove_if_empty(created)  # a refused study leaves no empty OUT behind
        if error.source in _OPTION_NAMES:
            raise InputError(_OPTION_NAMES[error.source], error.reason) from None
        raise
    if as_json:
        emit_json(document)
        return 0
    for subject in document["subjects"]:
        fit, cv_metrics = subject["fit"], subject["cv"]
        line = (f"{subject['subject']}: {subject['model']}; fit R² {fit['r2']:.3f}, RMSE {fit['rmse_nm']:.1f} N·m "
                f"({fit['rmse_pct']:.1f} % of peak)")
        if cv_metrics:
            line += (f"; {cv_metrics['scheme']} R² {cv_metrics['r2']:.3f}, RMSE {cv_metrics['rmse_nm']:.1f} N·m "
                     f"(uncalibrated R² {cv_metrics['uncalibrated']['r2']:.3f}, RMSE "
                     f"{cv_metrics['uncalibrated']['rmse_nm']:.1f} N·m)")
        click.echo(line)
        if subject["parameter_set"]:
            click.echo(f"  parameters: {subject['parameter_set_reason']}")
        for name, entry in subject["parameters"].items():
            low, high = entry["ci95"]
            interval = f"95 % {low:.3g}-{high:.3g}" if low is not None else "no interval"
            state = "identified" if entry["identified"] else "not identified"
            if entry.get("confounded_with"):
                state += f" (trades off with {', '.join(entry['confounded_with'])})"
            click.echo(f"  {name} = {entry['value']:.3g} ({interval}; {state})")
        for hit in subject["bounds_hit"]:
            click.echo(f"  on a bound: {hit}")
        click.echo(f"  model: {Path(out) / subject['osim']}")
    click.echo(f"results: {out}")
    return 0


def register(group: click.Group) -> None:
    """Add ``calibrate`` to the ``synergysim`` command group."""
    group.add_command(calibrate_command)
