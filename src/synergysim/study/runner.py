"""run_study: the whole pipeline over a study folder, cached per unit, serial or on Dask.

recordings -> trials -> activations -> knee torque per trial -> evolved patterns -> comparison,
then the study-level analyses (muscle-angle correlations, synergies, sub-maximal trials), the
geometry of the leg the report pictures, the figures and the HTML report. The stages are in
:mod:`synergysim.study.pipeline`, the units of work in :mod:`synergysim.study.stages`, where they
run in :mod:`synergysim.study.executors`, the progress display in :mod:`synergysim.study.progress`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from synergysim.errors import InputError
from synergysim.study import stages
from synergysim.study.calibration import CALIBRATION_TABLES
from synergysim.study.config import as_config, to_toml
from synergysim.study.executors import MemoryCache, make_executor
from synergysim.study.pipeline import run_pipeline
from synergysim.study.progress import Progress
from synergysim.study.provenance import build_provenance, utc_now
from synergysim.study.store import (
    UnitCache, atomic_write_bytes, atomic_write_json, atomic_write_text, file_sha256, write_cause, write_table,
)
from synergysim.task import table_for_joint

__all__ = ["EXIT_OK", "EXIT_SOME_FAILED", "Progress", "StudyResult", "run_study"]

#: Exit codes of a run (issue 6): all analysed, some recordings failed; 2 (unusable) is an InputError.
EXIT_OK, EXIT_SOME_FAILED = 0, 3


@dataclass
class StudyResult:
    """What a study run produced.

    ``tables``: name -> DataFrame (``recordings``, ``trials``, ``activations``, ``torques``,
    ``torque_muscles``, ``evolved``, ``comparison``, ``correlations``, ``synergies``,
    ``submaximal``, ``failures``); ``figures``: name -> matplotlib Figure (each drawn when first
    looked up, :class:`~synergysim.report.figures.LazyFigures`); ``out`` the output
    folder (None when run without one); ``exit_code`` 0 or 3 (some recordings failed).
    """

    tables: dict[str, pd.DataFrame]
    figures: dict
    provenance: dict
    config: dict
    out: Path | None = None
    report_path: Path | None = None
    exit_code: int = EXIT_OK
    extras: dict = field(default_factory=dict)

    @property
    def failures(self) -> pd.DataFrame:
        return self.tables["failures"]

    def __getitem__(self, name: str) -> pd.DataFrame:
        return self.tables[name]

    def summary(self) -> dict:
        """Counts, paths and the exit code, as plain values (the CLI's ``--json`` output)."""
        return {
            "out": None if self.out is None else str(self.out),
            "report": None if self.report_path is None else str(self.report_path),
            "exit_code": self.exit_code,
            "recordings": int(len(self.tables["recordings"])),
            "trials": int(len(self.tables["trials"])),
            "failures": self.tables["failures"].to_dict(orient="records"),
            "cutoff_hz": self.extras.get("cutoff_hz"),
            "cache": self.provenance.get("cache"),
        }


def run_study(path, config=None, *, out=None, workers=None, scheduler=None, resume=False, progress="auto") -> StudyResult:
    """Run the whole pipeline over the study folder ``path``.

    Parameters
    ----------
    path : path
        Study folder (the Leeds layout ``<Position>/<angle>deg/<subject>/<subject>_<angle>deg.csv``
        or any folder of recordings the readers know).
    config : dict or path, optional
        Full or partial configuration (sections of options) or a TOML file; defaults for the rest
        (see :mod:`synergysim.study.config`).
    out : path, optional
        Output folder: tables (Parquet + CSV), ``figures/``, ``config.toml``, ``provenance.json``,
        ``report.html``, and the unit cache. Without it nothing is written.
    workers : int, optional
        Run the units on a local Dask cluster of this many worker processes (loopback only).
    scheduler : str, optional
        Address of a running Dask scheduler to run the units on (workers must see the study folder).
    resume : bool
        Reuse the units cached in ``out`` by an earlier (possibly killed) run; without it the cache
        is cleared and every unit computed again. A unit is reused only when its input bytes and
        the configuration it depends on are unchanged.
    progress : {"auto", "rich", "stages", "plain", "quiet", "none"} or Progress
        Progress display on stderr (:class:`Progress`): a live bar per stage on a terminal, else one
        line per stage (``auto``); one line per unit (``plain``); only errors (``quiet``). Each
        stage's wall time is in the provenance (``stage_seconds``) whatever the display.

    Returns
    -------
    StudyResult
        ``exit_code`` 0 when every recording was analysed, 3 when some failed (listed in the
        ``failures`` table). A study with no usable recording raises :class:`InputError`.
    """
    started_clock = time.perf_counter()
    started = utc_now()
    config = as_config(config)
    config["reading"]["subjects"] = stages.subjects_option(config["reading"].get("subjects"))  # a table file read
    root = Path(path)
    if not root.exists():
        raise InputError(root, "the study folder does not exist")
    if not root.is_dir():
        raise InputError(root, "the study must be a folder of recordings")
    files, odd_entries = stages.find_study_entries(root)
    if not files:
        raise InputError(root, f"no recording files found (looked for {', '.join(stages.recording_extensions())})")
    out = None if out is None else Path(out)
    if out is not None:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise InputError(out, f"cannot create the output folder: {write_cause(error)}") from None
        cache = UnitCache(out / "cache")
        if not resume:
            cache.clear()
        for stale in out.rglob(".*.tmp"):  # half-written files of a killed run (never read)
            stale.unlink(missing_ok=True)
    else:
        cache = MemoryCache()
    progress = progress if isinstance(progress, Progress) else Progress(progress)
    counts = {kind: {"cached": 0, "computed": 0}
              for kind in ("recording", "activations", "model", "calibration", "trial", "analyses", "leg")}
    executor = None
    try:
        try:
            relative = {f.relative_to(root).as_posix(): f for f in files}
            executor = make_executor(workers, scheduler)  # a cluster's workers warm up while the inputs are hashed
            hashes = _input_hashes(relative)
            progress.log(f"study {root}: {len(relative)} file(s); execution {executor.description['mode']}")
            tables, extras = run_pipeline(root, relative, hashes, config, executor=executor, cache=cache,
                                          progress=progress, counts=counts, out=out, odd_entries=odd_entries)
            executor.close(wait=False)  # a cluster stops while the figures are drawn and the outputs written
            progress.stage("figures", 1)
            figures = _study_figures(tables, extras, config)
            progress.advance("figures", "study", "computed")
        except OSError as error:  # a folder of OUT that cannot be made (the files' own faults are InputErrors)
            raise _output_fault(error, out) from None
    except BaseException:
        if executor is not None:
            executor.close()
        raise
    finally:
        progress.close()
    try:
        return _finish(out, executor, root=root, config=config, hashes=hashes, counts=counts, started=started,
                       started_clock=started_clock, tables=tables, extras=extras, figures=figures,
                       stage_seconds=progress.stage_seconds)
    finally:
        executor.join()


def _finish(out, executor, *, root, config, hashes, counts, started, started_clock, tables, extras, figures,
            stage_seconds) -> StudyResult:
    """The run's provenance and result, its outputs written when it has a folder."""
    provenance = build_provenance(study=root, config=config, input_hashes=hashes, started=started,
                                  finished=utc_now(), execution=executor.description, cache=counts,
                                  model=extras["model"], model_files=extras["model_files"],
                                  stage_seconds=stage_seconds)
    provenance["wall_time_s"] = round(time.perf_counter() - started_clock, 3)
    exit_code = EXIT_SOME_FAILED if len(tables["failures"]) else EXIT_OK
    result = StudyResult(tables=tables, figures=figures, provenance=provenance, config=config, out=out,
                         exit_code=exit_code, extras=extras)
    if out is not None:
        try:
            result.report_path = _write_outputs(out, result)
        except OSError as error:
            raise _output_fault(error, out) from None
    return result


def _study_figures(tables, extras, config):
    """The report's figures of the run (matplotlib Figures by name, each drawn when first looked up)."""
    from synergysim.report.figures import LazyFigures, figure_builders

    return LazyFigures(figure_builders(tables, extras, config=config))


def _input_hashes(relative: dict[str, Path]) -> dict[str, str]:
    """The sha256 of every study file (:func:`_input_hash`), two files at a time: hashlib and the
    reads release the GIL, so a second core hashes too (a cluster's workers are still importing)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(relative, pool.map(_input_hash, relative.values())))


def _input_hash(path: Path) -> str:
    """sha256 of a study file; a file that cannot be read is left to its recording unit to report
    (a failure row, not the run's end)."""
    try:
        return file_sha256(path)
    except OSError as error:
        return f"unreadable: {error.errno}"


def _output_fault(error: OSError, out) -> InputError:
    """An output that cannot be written, as the InputError naming the path and the cause."""
    return InputError(error.filename or out, f"cannot write: {write_cause(error)}")


def _write_outputs(out: Path, result: StudyResult) -> Path:
    """Tables, figures, OpenSim files, the leg geometry, config, provenance and the report, each
    written atomically."""
    from synergysim.report import write_report
    from synergysim.report.figure_data import figure_data_npz, localisation_file_name, spectrum_data
    from synergysim.report.figures import write_figures

    joint = stages.study_task(result.config.get("model")).joint
    for name, table in result.tables.items():  # the angle column named by the task's joint
        write_table(out, name, table_for_joint(table, joint))
    for name in CALIBRATION_TABLES:  # the calibration of an earlier run in this folder
        if name not in result.tables:
            for suffix in (".parquet", ".csv"):
                (out / f"{name}{suffix}").unlink(missing_ok=True)
    if "calibration" not in result.extras and (out / "calibration").is_dir():
        for old in (out / "calibration").glob("*.osim"):
            old.unlink()
    figures_dir = out / "figures"
    figures_dir.mkdir(exist_ok=True)
    written = set()  # the figures' data (the report's browser figures draw them)
    for rel, data in result.extras.get("localisation_data", {}).items():  # arrays, or the file the run wrote
        if isinstance(data, Path):
            written.add(data)
        elif data:
            written.add(atomic_write_bytes(figures_dir / "localisation" / localisation_file_name(rel), figure_data_npz(data)))
    spectrum = spectrum_data(result.extras)
    if spectrum is not None:
        written.add(atomic_write_bytes(figures_dir / "spectrum.npz", figure_data_npz(spectrum)))
    for old in [*figures_dir.rglob("*.npz"), *figures_dir.rglob("*.png"), *figures_dir.rglob("*.svg")]:
        if old not in written:  # an earlier run's in this folder (figure files: drawn again below on request)
            old.unlink()
    opensim_dir = out / "opensim"
    written_files = {data if isinstance(data, Path) else atomic_write_bytes(opensim_dir / name, data)
                     for name, data in result.extras.get("opensim_files", {}).items()}  # bytes, or the file written
    for old in opensim_dir.glob("*") if opensim_dir.exists() else ():  # OpenSim files of an earlier run
        if old not in written_files:
            old.unlink()
    leg_path = out / "leg_geometry.json"
    if result.extras.get("leg") is not None:
        atomic_write_json(leg_path, result.extras["leg"])
    else:
        leg_path.unlink(missing_ok=True)
    extras = {k: v for k, v in result.extras.items()
              if k in ("cutoff_hz", "study", "notes", "activation_notes", "activation_methods", "calibration")}
    atomic_write_json(out / "extras.json", extras)
    atomic_write_text(out / "config.toml", to_toml(result.config))
    atomic_write_json(out / "provenance.json", result.provenance)
    if result.config["report"]["figures"] != "browser":  # PNG or SVG files on request, from what was stored
        write_figures(out, result.config["report"]["figures"], tables=result.tables)
    return write_report(out)
