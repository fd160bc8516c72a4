"""run_study: the whole pipeline over a study folder, cached per unit, serial or on Dask.

recordings -> trials -> activations -> knee torque per trial -> evolved patterns -> comparison,
then the study-level analyses (muscle-angle correlations, synergies, sub-maximal trials), the
geometry of the leg the report pictures, the figures and the HTML report. See
:mod:`synergysim.study.stages` for the units of work.
"""

from __future__ import annotations

import json
import logging
import re
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from synergysim.errors import InputError, check_option
from synergysim.study import stages
from synergysim.study.calibration import CALIBRATION_TABLES, calibration_mode, tables as calibration_tables
from synergysim.study.config import as_config, section_hash, to_toml
from synergysim.study.provenance import build_provenance, utc_now
from synergysim.study.store import (
    UnitCache, atomic_write_bytes, atomic_write_json, atomic_write_text, file_sha256, text_sha256, write_cause,
    write_table,
)

log = logging.getLogger("synergysim.study")

FAILURE_COLUMNS = ["file", "stage", "reason"]

#: Exit codes of a run (issue 6): all analysed, some recordings failed; 2 (unusable) is an InputError.
EXIT_OK, EXIT_SOME_FAILED = 0, 3


@dataclass
class StudyResult:
    """What a study run produced.

    ``tables``: name -> DataFrame (``recordings``, ``trials``, ``activations``, ``torques``,
    ``torque_muscles``, ``evolved``, ``comparison``, ``correlations``, ``synergies``,
    ``submaximal``, ``failures``); ``figures``: name -> matplotlib Figure; ``out`` the output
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


class _MemoryCache(UnitCache):
    """The unit cache of a run without an output folder (nothing is reused between runs)."""

    def __init__(self):  # no folder: the base class's root is not used
        self.root = None
        self.hits, self.misses = {}, {}
        self._store: dict = {}

    def get(self, kind, key):
        if (kind, key) in self._store:
            self.hits[kind] = self.hits.get(kind, 0) + 1
            return self._store[(kind, key)]
        self.misses[kind] = self.misses.get(kind, 0) + 1
        return self.MISSING

    def put(self, kind, key, value):
        self._store[(kind, key)] = value

    def keys(self, kind):
        return {k for (c, k) in self._store if c == kind}

    def clear(self):
        self._store.clear()


# ------------------------------------------------------------------------------------- progress


class Progress:
    """Progress over the stages of a run, on stderr (stdout stays clean for ``--json``).

    ``mode``:

    - ``"auto"``: ``"rich"`` when the stream is a terminal, ``"stages"`` otherwise;
    - ``"rich"``: a live bar per stage with the units done, the elapsed and the remaining time;
    - ``"stages"``: one line per stage when it ends (units, how many cached/computed/failed, seconds);
    - ``"plain"``: one line per unit (the log a script can follow unit by unit);
    - ``"quiet"``: only errors (:meth:`error`: a recording or trial that failed);
    - ``"none"``: nothing.

    ``stage_seconds`` holds each stage's wall time (from :meth:`stage` to its last unit), which the
    run records in its provenance and its report.
    """

    MODES = ("auto", "rich", "stages", "plain", "quiet", "none")

    def __init__(self, mode="auto", *, stream=None):
        check_option("progress", mode, (*self.MODES, None))
        self.stream = stream if stream is not None else sys.stderr
        if mode == "auto":
            mode = "rich" if getattr(self.stream, "isatty", lambda: False)() else "stages"
        self.mode = mode or "none"
        self.stage_seconds: dict[str, float] = {}
        self._bar = None
        self._tasks: dict = {}
        self._counts: dict = {}
        if self.mode == "rich":
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress as RichProgress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)

            console = Console(file=self.stream, force_terminal=True, stderr=self.stream is sys.stderr)
            self._bar = RichProgress(TextColumn("{task.description:<12}"), BarColumn(), MofNCompleteColumn(),
                                     TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(), console=console,
                                     transient=False)
            self._bar.start()

    def stage(self, name: str, total: int) -> None:
        """A stage of ``total`` units starts."""
        if self.mode == "rich":
            self._tasks[name] = self._bar.add_task(name, total=total)
        self._counts[name] = {"done": 0, "total": int(total), "cached": 0, "computed": 0, "failed": 0,
                              "started": time.perf_counter()}
        if self.mode == "plain":
            self._write(f"{name}: {total} unit(s)")
        if total == 0:
            self._finish(name)

    def advance(self, name: str, unit: str, status: str) -> None:
        """One unit of the stage ``name`` is done; ``status`` starts with cached, computed or failed."""
        counts = self._counts[name]
        counts["done"] += 1
        kind = status.split()[0] if status else ""
        if kind in ("cached", "computed", "failed"):
            counts[kind] += 1
        if self.mode == "rich":
            self._bar.update(self._tasks[name], advance=1)
        elif self.mode == "plain":
            self._write(f"{name} {counts['done']}/{counts['total']} {unit}: {status}")
        if counts["done"] == counts["total"]:
            self._finish(name)

    def _finish(self, name: str) -> None:
        counts = self._counts[name]
        seconds = time.perf_counter() - counts["started"]
        self.stage_seconds[name] = round(self.stage_seconds.get(name, 0.0) + seconds, 3)
        if self.mode == "stages":
            parts = [f"{counts[k]} {k}" for k in ("cached", "computed", "failed") if counts[k]]
            detail = f" ({', '.join(parts)})" if parts else ""
            self._write(f"{name}: {counts['total']} unit(s){detail} in {seconds:.2f} s")

    def log(self, message: str) -> None:
        """An information line (not shown with ``quiet``)."""
        if self.mode == "rich":
            self._bar.console.log(message)
        elif self.mode in ("plain", "stages"):
            self._write(message)

    def warn(self, message: str) -> None:
        """A warning (not shown with ``quiet``)."""
        if self.mode == "rich":
            self._bar.console.log(f"[yellow]{message}[/yellow]")
        elif self.mode in ("plain", "stages"):
            self._write(f"warning: {message}")

    def error(self, message: str) -> None:
        """An error the run goes on after (a recording that failed): shown in every mode but ``none``."""
        if self.mode in ("quiet", "plain", "stages"):
            self._write(f"failed: {message}")
        elif self.mode == "rich":
            self._bar.console.log(f"[red]{message}[/red]")

    def _write(self, message: str) -> None:
        print(f"synergysim: {message}", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


# ------------------------------------------------------------------------------------ executors


class _SerialExecutor:
    description = {"mode": "serial"}

    def run(self, function, calls):
        for unit_id, args in calls:
            yield unit_id, function(*args)

    def close(self):
        pass


class _DaskExecutor:
    """Units on Dask distributed: a LocalCluster of ``workers`` processes, or a running scheduler."""

    def __init__(self, *, workers=None, scheduler=None):
        logging.getLogger("distributed").setLevel(logging.WARNING)
        from distributed import Client, LocalCluster

        self._cluster = None
        if scheduler is not None:
            try:
                self.client = Client(scheduler)  # the connect timeout of the Dask config (30 s by default)
            except (OSError, TimeoutError, ValueError) as error:
                raise InputError("scheduler", f"cannot connect to the Dask scheduler at {scheduler}: {error}") from None
            self.description = {"mode": "dask-scheduler", "scheduler": str(scheduler), "workers": None}
        else:
            import dask

            # the workers' statistical profiler costs about 20 % of a unit's time (the GA is pure Python)
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self._cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                             host="127.0.0.1", dashboard_address=None)
            self.client = Client(self._cluster)
            self.description = {"mode": "dask-local-cluster", "workers": int(workers)}

    def run(self, function, calls):
        from distributed import as_completed

        futures = {}
        for unit_id, args in calls:
            futures[self.client.submit(function, *args, pure=False)] = unit_id
        for future in as_completed(futures):
            try:
                value = future.result()
            except Exception as error:  # a worker lost (killed, out of memory): the unit failed, the run goes on
                value = {"failure": {"stage": "worker", "reason": f"{type(error).__name__}: {error}"}}
            yield futures[future], value

    def close(self):
        if self.description.get("workers") is None:
            try:  # the workers that were there at the end of the run
                self.description["workers"] = len(self.client.nthreads())
            except Exception:
                pass
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def _executor(workers, scheduler):
    if workers is not None and scheduler is not None:
        raise InputError("workers", "give either a number of workers (a local cluster) or a scheduler address (an existing one), not both")
    if workers is None and scheduler is None:
        return _SerialExecutor()
    if workers is not None and int(workers) < 1:
        raise InputError("workers", f"must be at least 1, got {workers}")
    return _DaskExecutor(workers=workers, scheduler=scheduler)


def _run_units(kind, units, function, *, executor, cache, progress, counts, group_of=None, group_function=None):
    """Run ``units`` (list of (unit_id, key, args)); cached ones are reused, the rest computed and
    cached as each finishes. Returns unit_id -> result.

    With ``group_of`` (unit_id -> group), the pending units of a group are computed in one call
    ``group_function(list of args) -> list of results`` (e.g. a recording's trials, their searches
    batched); each unit is still cached on its own, so a resumed run redoes only unfinished units.
    """
    results = {}
    pending = []
    progress.stage(kind, len(units))
    for unit_id, key, args in units:
        value = cache.get(kind, key)
        if value is UnitCache.MISSING:
            pending.append((unit_id, key, args))
        else:
            results[unit_id] = value
            counts[kind]["cached"] += 1
            progress.advance(kind, unit_id, "cached")
    keys = {unit_id: key for unit_id, key, _ in pending}
    if group_of is None:
        calls = [(unit_id, args) for unit_id, _, args in pending]
        done = ({unit_id: value} for unit_id, value in executor.run(function, calls))
    else:
        groups: dict = {}
        for unit_id, _, args in pending:
            groups.setdefault(group_of(unit_id), []).append((unit_id, args))
        members = {group: [unit_id for unit_id, _ in items] for group, items in groups.items()}
        calls = [(group, ([args for _, args in items],)) for group, items in groups.items()]
        done = (_group_results(members[group], value) for group, value in executor.run(group_function, calls))
    for values in done:
        for unit_id, value in values.items():
            results[unit_id] = value
            counts[kind]["computed"] += 1
            if "failure" not in value:
                cache.put(kind, keys[unit_id], value)
                seconds = value.get("seconds")
                progress.advance(kind, unit_id, "computed" if seconds is None else f"computed ({seconds:.2f} s)")
            else:
                progress.advance(kind, unit_id, f"failed ({value['failure']['reason']})")
    return results


def _group_results(unit_ids, value) -> dict:
    """unit_id -> result of a group's call: its list of results, or the group's failure (a worker
    lost) for each of its units."""
    if isinstance(value, dict) and "failure" in value:
        return {unit_id: value for unit_id in unit_ids}
    return dict(zip(unit_ids, value))


def _study_unit(kind, key, compute, *, cache, progress, counts):
    """One study-level unit (computed in this process): the cached value, or ``compute()`` cached."""
    progress.stage(kind, 1)
    value = cache.get(kind, key)
    status = "cached"
    if value is UnitCache.MISSING:
        value = compute()
        cache.put(kind, key, value)
        status = "computed"
    counts[kind][status] += 1
    progress.advance(kind, "study", status)
    return value


# ---------------------------------------------------------------------------------------- run


def _frame(rows, columns=None) -> pd.DataFrame:
    frame = pd.DataFrame(rows, columns=columns) if rows else pd.DataFrame(columns=columns or [])
    return frame


def _table_hash(frame: pd.DataFrame) -> str:
    """sha256 of a table's columns and values (what a unit computed from it depends on)."""
    rows = pd.util.hash_pandas_object(frame, index=False).to_numpy().tobytes() if len(frame) else b""
    return text_sha256(",".join(map(str, frame.columns)), rows.hex())


def _sort(frame: pd.DataFrame, by) -> pd.DataFrame:
    by = [c for c in by if c in frame.columns]
    if not by or frame.empty:
        return frame.reset_index(drop=True)
    return frame.sort_values(by, kind="mergesort").reset_index(drop=True)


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
    files = stages.find_recordings(root)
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
        cache = _MemoryCache()
    progress = progress if isinstance(progress, Progress) else Progress(progress)
    counts = {kind: {"cached": 0, "computed": 0}
              for kind in ("recording", "activations", "model", "calibration", "trial", "analyses", "leg")}
    executor = None
    try:
        relative = {f.relative_to(root).as_posix(): f for f in files}
        hashes = {rel: _input_hash(f) for rel, f in relative.items()}
        executor = _executor(workers, scheduler)
        progress.log(f"study {root}: {len(relative)} file(s); execution {executor.description['mode']}")
        tables, extras = _pipeline(root, relative, hashes, config, executor=executor, cache=cache,
                                   progress=progress, counts=counts, out=out)
        progress.stage("figures", 1)
        figures = _study_figures(tables, extras, config)
        progress.advance("figures", "study", "computed")
    except OSError as error:  # a folder of OUT that cannot be made (the files' own faults are InputErrors)
        raise _output_fault(error, out) from None
    finally:
        if executor is not None:
            executor.close()
        progress.close()
    provenance = build_provenance(study=root, config=config, input_hashes=hashes, started=started,
                                  finished=utc_now(), execution=executor.description, cache=counts,
                                  model=extras["model"], model_files=extras["model_files"],
                                  stage_seconds=progress.stage_seconds)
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


def _study_figures(tables, extras, config) -> dict:
    """The report's figures of the run (matplotlib Figures by name)."""
    from synergysim.report.figures import study_figures

    figures = study_figures(tables, extras, config=config)
    if "closed_loop_fit" in tables:
        from synergysim.report.closed_loop_section import closed_loop_figures
        figures.update(closed_loop_figures(tables))
    return figures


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


def _pipeline(root, relative, hashes, config, *, executor, cache, progress, counts, out):
    failures: list[dict] = []
    # 1. recording units: read, localise trials
    recording_config = stages.recording_config(config)
    recording_section = section_hash(recording_config, "reading", "trials", "activations", "report")
    units = []
    for rel, file in relative.items():
        key = text_sha256("recording", stages.UNIT_VERSION, rel, hashes[rel], recording_section)
        units.append((rel, key, (str(file), str(root), recording_config)))
    recording_results = _run_units("recording", units, stages.recording_unit, executor=executor, cache=cache,
                                   progress=progress, counts=counts)
    good = {}  # recording id -> its rows (each sheet of a workbook is a recording: file.xlsx[Sheet])
    file_of = {}  # recording id -> the study file holding it
    for rel in relative:
        value = recording_results[rel]
        parts = value.get("recordings") or [{"id": rel, "failure": value["failure"]}]
        for part in parts:
            if "failure" in part:
                failures.append({"file": part["id"], "stage": part["failure"]["stage"],
                                 "reason": part["failure"]["reason"]})
                progress.error(f"{part['id']}: {part['failure']['reason']}")
                continue
            good[part["id"]], file_of[part["id"]] = part, rel
            for warning in part.get("warnings", []):
                progress.warn(f"{part['id']}: {warning}")
    if not good:
        if out is not None:
            write_table(out, "failures", _frame(failures, FAILURE_COLUMNS))
        listed = "; ".join(f"{f['file']}: {f['reason']}" for f in failures[:3])
        raise InputError(root, f"no usable recording ({len(failures)} file(s) failed: {listed})")

    # 2. activations, study level
    activation_key = text_sha256("activations", stages.UNIT_VERSION,
                                 *sorted(key for rel, key, _ in units if rel in set(file_of.values())),
                                 section_hash(config, "reading", "trials", "activations"))
    activations = _study_unit("activations", activation_key, lambda: stages.study_activations(
        [part["activity"] for part in good.values()], config, where=str(root)),
        cache=cache, progress=progress, counts=counts)
    for part in good.values():  # each recording's share is in the table now
        part.pop("activity", None)
    for rel, reason in activations["failures"].items():
        failures.append({"file": rel, "stage": "activations", "reason": reason})
        progress.error(f"{rel}: {reason}")
        good.pop(rel, None)
    activation_table = _sort(activations["table"], ["recording", "trial", "muscle"])

    # 3. the knee model (a [model] section that gives none is an unusable configuration), then the
    # trial units: torque of the natural pattern, the trial as OpenSim files, evolved patterns
    model_files = _model_files(config["model"])
    model_section = text_sha256(section_hash(config, "model"), *(f"{p}={h}" for p, h in model_files.items()))
    model = _study_unit("model", text_sha256("model", stages.UNIT_VERSION, model_section),
                        lambda: stages.model_description(config["model"]), cache=cache, progress=progress, counts=counts)

    # 3a. calibration against the dynamometer (a study-level unit; off for a study without torque
    # unless asked for), each calibrated subject's .osim written where its trial units load it
    trial_table = _sort(_frame([row for v in good.values() for row in v["trials"]]), ["recording", "trial"])
    calibration = None
    calibration_notes: list[str] = []
    if calibration_mode(config["calibration"], trial_table) != "off":
        calibration_key = text_sha256("calibration", stages.UNIT_VERSION, activation_key, _table_hash(trial_table),
                                      section_hash(config, "calibration"), model_section)
        calibration = _study_unit("calibration", calibration_key,
                                  lambda: stages.calibration_unit(activation_table, trial_table, config),
                                  cache=cache, progress=progress, counts=counts)
        for subject, reason in calibration["failures"].items():
            calibration_notes.append(f"subject {subject} not calibrated (generic model): {reason}")
            progress.warn(calibration_notes[-1])
    with tempfile.TemporaryDirectory(prefix="synergysim-calibrated-") as scratch:
        osim_dir = (out / "calibration") if out is not None else Path(scratch)
        subject_models = _calibrated_models(calibration, config["model"], osim_dir)
        trial_results, trial_units = _trial_results(activation_table, config, model_section, subject_models,
                                                    calibration, executor=executor, cache=cache, progress=progress,
                                                    counts=counts)
    rows = {name: [] for name in ("torques", "torque_muscles", "evolved", "comparison")}
    stems = _opensim_stems(sorted(good))
    opensim_files = {}
    for unit_id, _, _ in trial_units:
        value = trial_results[unit_id]
        for name in rows:
            rows[name].extend(value.get(name, []))
        rel, trial = unit_id.rsplit("#", 1)
        for ending, data in value.get("opensim_files", {}).items():
            opensim_files[f"{stems[rel]}_trial{trial}_{ending}"] = data
        if "failure" in value:
            rel = unit_id.rsplit("#", 1)[0]
            failures.append({"file": rel, "stage": value["failure"]["stage"],
                             "reason": f"trial {unit_id.rsplit('#', 1)[1]}: {value['failure']['reason']}"})
            progress.error(f"{rel}: {failures[-1]['reason']}")
    keys = ["recording", "trial"]
    torques = _with_measured(_sort(_frame(rows["torques"]), [*keys, "method"]), trial_table)
    tables = {
        "recordings": _sort(_frame([v["recording"] for v in good.values()]), ["recording"]),
        "trials": trial_table,
        "activations": activation_table,
        "torques": torques,
        "torque_muscles": _sort(_frame(rows["torque_muscles"]), [*keys, "muscle"]),
        "evolved": _sort(_frame(rows["evolved"]), [*keys, "run", "muscle"]),
        "comparison": _sort(_frame(rows["comparison"]), [*keys, "run"]),
    }
    if not tables["recordings"].empty:
        tables["recordings"]["sha256"] = tables["recordings"]["file"].map(hashes)
    tables["clipping"] = activations["clipping"]
    tables.update(calibration_tables(calibration))

    # 4. study-level analyses (correlations, synergies, sub-maximal trials), a unit keyed by the
    # content of the tables they read and their own configuration sections
    analysis_key = text_sha256("analyses", stages.UNIT_VERSION, _table_hash(tables["activations"]),
                               _table_hash(tables["torques"]), section_hash(config, "correlations", "synergies", "submaximal"))
    analyses = dict(_study_unit("analyses", analysis_key, lambda: stages.study_analyses(tables, config),
                                cache=cache, progress=progress, counts=counts))
    notes = calibration_notes + [f"{name} not computed: {reason}" for name, reason in analyses.pop("failures", {}).items()]
    for note in notes:
        progress.warn(note)
    tables.update(analyses)
    tables["failures"] = _sort(_frame(failures, FAILURE_COLUMNS), ["file", "stage"])

    # 4b. the closed loop ([closed_loop] enabled = true; off by default): the descending drive
    # fitted per angle to the activations and a hold with it, a study-level unit
    from synergysim.study import closed_loop_stage
    if config["closed_loop"]["enabled"]:
        counts.setdefault("closed_loop", {"cached": 0, "computed": 0})
        tables.update(_study_unit("closed_loop", closed_loop_stage.cache_key(_table_hash(activation_table), config, model_section),
                                  lambda: closed_loop_stage.closed_loop_unit(activation_table, config, progress=progress.log),
                                  cache=cache, progress=progress, counts=counts))
    elif out is not None:
        closed_loop_stage.remove_tables(out)

    # 5. the leg the report pictures (the strongest trial), its geometry computed here, once
    leg = None
    trial = stages.leg_trial(tables["torques"], tables["activations"]) if config["report"]["leg_picture"] else None
    if trial is not None:
        key = text_sha256("leg", stages.UNIT_VERSION, json.dumps(trial, sort_keys=True), model_section)
        try:
            leg = _study_unit("leg", key, lambda: stages.leg_unit(trial, config["model"]), cache=cache,
                              progress=progress, counts=counts)
        except Exception as error:  # no leg picture; the run goes on
            notes.append(f"leg picture not drawn: {type(error).__name__}: {error}")
            progress.warn(notes[-1])
    extras = {
        "cutoff_hz": activations.get("cutoff_hz"),
        "spectrum": activations.get("spectrum"),
        "cutoff": activations.get("cutoff"),
        "quality": activations.get("quality"),
        "localisation_png": {rel: v.get("localisation_png") for rel, v in good.items()},
        "study": str(root),
        "notes": notes,
        "activation_notes": activations["notes"],
        "activation_methods": activations["methods"],
        "unit_seconds": {"recording": {rel: recording_results[rel].get("seconds") for rel in relative}},
        "model": model,
        "model_files": model_files,
        "leg": leg,
        "opensim_files": opensim_files,
    }
    if calibration is not None:
        extras["calibration"] = {
            "mode": calibration["mode"], "failures": calibration["failures"],
            "method": _calibration_method_text(),
            "subjects": {s: {k: v for k, v in entry.items() if k != "osim"} for s, entry in calibration["subjects"].items()},
            "osim": {s: text_sha256(entry["osim"].hex()) for s, entry in calibration["subjects"].items()},
        }
    return tables, extras


def _calibration_method_text() -> str:
    from synergysim.calibration.measured import METHOD_TEXT

    return METHOD_TEXT


def _calibrated_models(calibration, model_options: dict, folder: Path) -> dict[str, dict]:
    """Subject -> the ``[model]`` options of its calibrated ``.osim`` (written into ``folder``) and
    the file's sha256; empty without calibration."""
    if calibration is None or not calibration["subjects"]:
        return {}
    folder.mkdir(parents=True, exist_ok=True)
    models = {}
    for subject, entry in calibration["subjects"].items():
        path = atomic_write_bytes(folder / f"{subject}.osim", entry["osim"])
        options = {key: value for key, value in model_options.items() if key in ("hip_flexion_deg", "ankle_deg", "muscle_map",
                                                                                  "opensim_files")}
        models[subject] = {"options": {**options, "path": str(path)}, "sha256": file_sha256(path),
                           "label": entry["model"]}
    for old in folder.glob("*.osim"):  # calibrated models of an earlier run in this folder
        if old.stem not in models:
            old.unlink()
    return models


def _trial_results(activation_table, config, model_section, subject_models, calibration, *, executor, cache,
                   progress, counts):
    """The trial units (torque, OpenSim files, evolved patterns) of every trial: each calibrated
    subject's on its calibrated model with its calibrated activations, the others on the generic model."""
    from synergysim.study.calibration import calibrated_activations

    base_config = {"model": config["model"], "torque": config["torque"], "evolve": config["evolve"]}
    trial_section = text_sha256(model_section, section_hash(base_config, "torque", "evolve"))
    trial_units = []
    for (rel, trial), group in activation_table.groupby(["recording", "trial"], sort=True):
        first = group.iloc[0]
        subject = str(first["subject"])
        activations_dict = {str(m): float(a) for m, a in zip(group["muscle"], group["activation"])}
        trial_config, section = base_config, trial_section
        label = None
        if calibration is not None:
            label = "generic (not calibrated)"
        if subject in subject_models:
            chosen = subject_models[subject]
            activations_dict = calibrated_activations(group, calibration["subjects"][subject])
            trial_config = {**base_config, "model": chosen["options"]}
            section = text_sha256(trial_section, chosen["sha256"])
            label = chosen["label"]
        payload = {"recording": rel, "subject": first["subject"], "knee_angle_deg": float(first["knee_angle_deg"]),
                   "position": first.get("position"), "trial": int(trial), "activations": activations_dict}
        if label is not None:
            payload["model_label"] = label
        unit_id = f"{rel}#{int(trial)}"
        key = text_sha256("trial", stages.UNIT_VERSION, unit_id, json.dumps(payload, sort_keys=True, default=str), section)
        trial_units.append((unit_id, key, (payload, trial_config)))
    results = _run_units("trial", trial_units, stages.trial_unit, executor=executor, cache=cache, progress=progress,
                         counts=counts, group_of=_trial_group, group_function=_trials_of_group)
    return results, trial_units


def _trial_group(unit_id: str) -> str:
    """The group a trial unit is computed in: its recording (``file#trial`` -> ``file``)."""
    return unit_id.rsplit("#", 1)[0]


def _trials_of_group(arguments) -> list[dict]:
    """The trial units of one recording (``[(payload, config), ...]``, one model) in one call
    (:func:`stages.trials_unit`: its searches batched)."""
    return stages.trials_unit([payload for payload, _ in arguments], arguments[0][1])


#: The measured columns of the trials table that the torques table repeats.
MEASURED_COLUMNS = ("measured_torque_nm", "measured_angle_deg")


def _with_measured(torques: pd.DataFrame, trials: pd.DataFrame) -> pd.DataFrame:
    """The torques table with each trial's measured torque and angle beside (when the study has them)."""
    columns = [c for c in MEASURED_COLUMNS if c in trials.columns]
    if not columns or torques.empty:
        return torques
    measured = trials[["recording", "trial", *columns]]
    return torques.merge(measured, on=["recording", "trial"], how="left", sort=False)


def _model_files(model_options: dict) -> dict[str, str]:
    """The files a ``[model]`` section names (the ``.osim`` model, a muscle-map TOML): path -> sha256
    (what the model units depend on besides the options; a missing file is left to the model to report)."""
    files = {}
    for key in ("path", "muscle_map"):
        value = model_options.get(key)
        if isinstance(value, str) and value and Path(value).is_file():
            files[value] = file_sha256(value)
    return files


def _opensim_stems(recordings: list[str]) -> dict[str, str]:
    """Recording id -> the stem of its trials' OpenSim files: the file's own stem
    (``p1_60deg``; ``book_Sheet_2`` for the sheet ``Sheet 2`` of ``book.xlsx``), or its path with
    ``__`` for ``/`` where two recordings share a stem."""
    def parts(rid):
        file, _, sheet = rid.partition("[")
        sheet = re.sub(r"[^A-Za-z0-9_.-]+", "_", sheet[:-1]) if sheet.endswith("]") else ""
        return Path(file).with_suffix(""), (f"_{sheet}" if sheet else "")

    stems = {rel: parts(rel)[0].name + parts(rel)[1] for rel in recordings}
    shared = {stem for stem in stems.values() if list(stems.values()).count(stem) > 1}
    return {rel: (parts(rel)[0].as_posix().replace("/", "__") + parts(rel)[1] if stem in shared else stem)
            for rel, stem in stems.items()}


def _write_outputs(out: Path, result: StudyResult) -> Path:
    """Tables, figures, OpenSim files, the leg geometry, config, provenance and the report, each
    written atomically."""
    from synergysim.report import write_report
    from synergysim.report.figures import figure_png

    for name, table in result.tables.items():
        write_table(out, name, table)
    for name in CALIBRATION_TABLES:  # the calibration of an earlier run in this folder
        if name not in result.tables:
            for suffix in (".parquet", ".csv"):
                (out / f"{name}{suffix}").unlink(missing_ok=True)
    if "calibration" not in result.extras and (out / "calibration").is_dir():
        for old in (out / "calibration").glob("*.osim"):
            old.unlink()
    figures_dir = out / "figures"
    figures_dir.mkdir(exist_ok=True)
    dpi = int(result.config["report"]["dpi"])
    written = set()
    for name, figure in result.figures.items():
        written.add(atomic_write_bytes(figures_dir / f"{name}.png", figure_png(figure, dpi=dpi)))
    for rel, png in result.extras.get("localisation_png", {}).items():
        if png:
            written.add(atomic_write_bytes(figures_dir / "localisation" / (rel.replace("/", "__") + ".png"), png))
    for old in figures_dir.rglob("*.png"):  # figures of an earlier run in this folder that this run did not draw
        if old not in written:
            old.unlink()
    opensim_dir = out / "opensim"
    written_files = {atomic_write_bytes(opensim_dir / name, data) for name, data in result.extras.get("opensim_files", {}).items()}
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
    return write_report(out)
