"""The study configuration's schema: every ``[section] key`` with its type, range or choices,
default and one line of documentation, declared once.

The TOML loader (:mod:`synergysim.study.config`) checks every value against it when the
configuration is read, the command line takes its options' defaults from it, the unit cache keys
hash the sections it gives, and the written-back ``config.toml`` carries each key's line of
documentation as a comment. A package with a default of its own (the GA's 20 generations,
:mod:`synergysim.evolve`) takes it from here (:func:`default`), so there is one number.

This module imports no synergysim package, so every package may import it.

>>> default("evolve", "generations"), KEYS["evolve", "population"].doc
(20, 'individuals of the GA (CMA-ES) population (the paper: 50)')
>>> check("closed_loop", "step_ms", 0)
Traceback (most recent call last):
...
ValueError: [closed_loop] step_ms must lie in [1, 20], got 0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: The value types a key may have: ``bool``, ``int`` (a whole number), ``float`` (any finite
#: number), ``str``, ``list[str]``, ``list[float]``, ``band`` (two numbers, low < high, Hz) and
#: ``table`` (a TOML table). A key's ``kind`` is one of them or a tuple of alternatives.
KINDS = ("bool", "int", "float", "str", "list[str]", "list[float]", "band", "table")


@dataclass(frozen=True)
class Key:
    """One option of the study configuration.

    ``kind`` the type (or a tuple of alternatives, :data:`KINDS`); ``default`` (None: unset, the
    stage's own behaviour); ``doc`` one line; ``low``/``high`` the range of a number (or of each
    number of a list), ``open_low``/``open_high`` excluding the bound; ``choices`` the allowed
    values; ``also`` further literal values a number key takes (``n_trials = "auto"``);
    ``multiple_of`` a step a number must be a whole multiple of; ``unset`` whether None is allowed.
    """

    section: str
    name: str
    kind: str | tuple[str, ...]
    default: object
    doc: str
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    choices: tuple | None = None
    also: tuple = ()
    multiple_of: float | None = None
    unset: bool = False

    @property
    def kinds(self) -> tuple[str, ...]:
        return self.kind if isinstance(self.kind, tuple) else (self.kind,)

    @property
    def where(self) -> str:
        return f"[{self.section}] {self.name}"

    def range_text(self) -> str | None:
        """The range in words (``[1, 20]``, ``(0, 1]``, ``at least 1``), None without one."""
        if self.low is not None and self.high is not None:
            return f"{'(' if self.open_low else '['}{self.low:g}, {self.high:g}{')' if self.open_high else ']'}"
        if self.low is not None:
            return f"{'above' if self.open_low else 'at least'} {self.low:g}"
        if self.high is not None:
            return f"{'below' if self.open_high else 'at most'} {self.high:g}"
        return None


def _k(section, name, kind, default, doc, **limits) -> Key:
    if default is None:
        limits.setdefault("unset", True)
    return Key(section, name, kind, default, doc, **limits)


#: Section -> one line saying what the section configures (the written config.toml's comments).
SECTIONS: dict[str, str] = {
    "reading": "reading every file of the study (synergysim.io.read) and grouping its recordings by subject",
    "trials": "trial localisation (synergysim.emg.localise_trials; the paper: 6 contractions per recording)",
    "activations": "muscle activations (synergysim.emg.compute_activations; the paper's method or SENIAM's)",
    "correlations": "muscle-angle correlations (synergysim.emg.muscle_angle_correlations; the paper's Fig. 8)",
    "synergies": "muscle synergies by NMF (synergysim.synergies.sweep_synergies; the number chosen by VAF)",
    "submaximal": "sub-maximal trials flagged from the knee torques (synergysim.emg.flag_submaximal; the paper's Fig. 9)",
    "model": "the musculoskeletal model (synergysim.model.build_knee_model, or a model file) and the task",
    "torque": "the joint torque of each trial (isometric, or the paper's counter-torque protocol)",
    "evolve": "evolved activation patterns per trial (synergysim.evolve.evolve_activations; the paper's GA)",
    "calibration": "calibration against the dynamometer or normative values (synergysim.study.calibration)",
    "report": "the HTML report",
    "closed_loop": "the NEST spinal circuit in closed loop (synergysim.study.closed_loop_stage); off unless enabled",
}

_SCHEMA: tuple[Key, ...] = (
    # ------------------------------------------------------------------------------ reading
    _k("reading", "torque_nm_per_unit", "float", None,
       "N·m per unit of a torque channel whose file gives no unit (Spike2's k_torque; negative for a flexion-positive channel)"),
    _k("reading", "subjects", ("str", "table"), None,
       "subject of the recordings: one name, a table file = subject, or a CSV/TOML file of them (unset: each path's participant folder)"),
    _k("reading", "sheet", ("str", "int"), None,
       "Excel workbooks: only this sheet (name or 1-based position; unset: every sheet a recording, file.xlsx[Sheet])",
       low=1),
    _k("reading", "columns", ("str", "list[str]"), None,
       'names of the columns of headerless sheets or CSV files, e.g. "VL,BF,TA,MG"'),
    _k("reading", "rate_hz", "float", None, "EMG sampling rate (Hz) of files without a time column", low=0, open_low=True),
    # ------------------------------------------------------------------------------ trials
    _k("trials", "n_trials", "int", 6, 'contractions per recording (k of K-means; the paper: 6), or "auto" (silhouette)',
       low=1, also=("auto",)),
    _k("trials", "window_s", "float", 0.25, "spectrogram window (s) of the activity curve", low=0, open_low=True),
    _k("trials", "nfft", "int", "fast",
       'FFT length (samples) of the spectrogram\'s segments: "fast" zero-pads to a fast length, "nperseg" does not (before issue 22)',
       low=8, also=("fast", "nperseg")),
    _k("trials", "overlap", "float", 0.5, "overlap of the spectrogram windows (fraction)", low=0, high=1, open_high=True),
    _k("trials", "band_hz", "band", (20.0, 450.0), "frequency band (Hz) of the activity curve (unset: the whole spectrum)",
       low=0, unset=True),
    _k("trials", "noise_percentile", "float", 10.0, "percentile of the activity curve taken as the noise floor", low=0, high=100),
    _k("trials", "activity_percentile", "float", 99.0, "percentile of the activity curve taken as the activity level",
       low=0, high=100),
    _k("trials", "threshold_fraction", "float", 0.5, "threshold between noise (0) and activity (1) on a dB scale", low=0, high=1),
    _k("trials", "min_snr_db", "float", 6.0, "below this activity-to-noise ratio (dB) a recording has no contraction"),
    _k("trials", "min_event_run_s", "float", 0.5, "runs of events shorter than this (s) are artefacts", low=0),
    _k("trials", "min_rest_s", "float", 0.3, "events closer than this (s) belong to one contraction", low=0),
    _k("trials", "min_trial_s", "float", 1.0, "contractions shorter than this (s) are dropped", low=0),
    _k("trials", "max_gap_s", "float", 3.0, "longest pause (s) inside one contraction", low=0),
    _k("trials", "max_trials", "int", 20, 'largest number of contractions n_trials = "auto" tries', low=2),
    _k("trials", "random_state", "int", 0, "seed of K-means", low=0),
    _k("trials", "n_init", "int", 10, "K-means restarts", low=1),
    _k("trials", "muscles", "list[str]", None, "channels summed into the activity curve (unset: every EMG channel)"),
    _k("trials", "from_signals", "bool", True,
       "a recording without rest takes its trials from start/end events or the torque/force plateaus"),
    # ------------------------------------------------------------------------------ activations
    _k("activations", "method", "str", "paper",
       'paper (Feldotto et al. 2022: frequency-weighted amplitude below a study-wide cut-off) or standard (SENIAM envelope)',
       choices=("paper", "standard")),
    _k("activations", "muscles", "list[str]", None, "muscles analysed (unset: every recorded channel)"),
    _k("activations", "cutoff_hz", "float", None, "paper method: a given cut-off (Hz) instead of the study's heuristic",
       low=0, open_low=True),
    _k("activations", "low_hz", "float", 20.0, "paper method: lowest frequency (Hz) of the feature", low=0),
    _k("activations", "n_bins", "int", 50, "paper method: histogram bins of the cut-off heuristic", low=2),
    _k("activations", "n_sd", "float", 1.0, "paper method: standard deviations of the cut-off heuristic", low=0),
    _k("activations", "reference_muscle", "str", "default",
       'muscle whose reference normalises all ("default": RF for the paper; e.g. "VL" for a study without RF)'),
    _k("activations", "clip", "bool", True,
       "ratios above 1 clipped to 1 (counted in OUT/clipping), or false: the group divided by its largest ratio"),
    _k("activations", "scope", "str", "subject", "over which trials the reference is the maximum",
       choices=("subject", "recording", "trial")),
    _k("activations", "band_hz", "band", (20.0, 450.0), "standard method: band-pass edges (Hz; SENIAM)", low=0),
    _k("activations", "envelope_hz", "float", 6.0, "standard method: envelope low-pass (Hz)", low=0, open_low=True),
    _k("activations", "order", "int", 4, "standard method: Butterworth order", low=1),
    _k("activations", "window_s", "float", None, "standard method: RMS window (s) centred on each trial (unset: the whole trial)",
       low=0, open_low=True),
    # ------------------------------------------------------------------------------ correlations
    _k("correlations", "value", "str", "activation", "the activation table's column correlated with the knee angle"),
    _k("correlations", "method", "str", "pearson", "correlation coefficient (scipy.stats)", choices=("pearson", "spearman")),
    _k("correlations", "pooled", "bool", True, "also the correlation of all subjects pooled"),
    # ------------------------------------------------------------------------------ synergies
    _k("synergies", "vaf_threshold", "float", 0.9, "smallest overall VAF accepted (Torres-Oviedo et al. 2006)",
       low=0, high=1, open_low=True),
    _k("synergies", "muscle_vaf_threshold", "float", None, "smallest VAF of every muscle (e.g. 0.75, Clark et al. 2010; unset: off)",
       low=0, high=1, open_low=True),
    _k("synergies", "n_synergies", "int", None, "a fixed number of synergies (unset: chosen by VAF)", low=1),
    _k("synergies", "max_synergies", "int", None, "largest number of synergies fitted (unset: the number of muscles)", low=1),
    _k("synergies", "n_restarts", "int", 10, "NMF restarts per rank (the best kept)", low=1),
    _k("synergies", "random_state", "int", 0, "seed of the NMF restarts", low=0),
    _k("synergies", "muscles", "list[str]", None, "muscles of the NMF (unset: every muscle of the table)"),
    _k("synergies", "tol", "float", 1e-4, "NMF stopping tolerance (scikit-learn)", low=0),
    _k("synergies", "max_iter", "int", 200, "NMF iterations at most (scikit-learn)", low=1),
    _k("synergies", "warm_start", "bool", True, "each rank starts from the previous rank's factors"),
    _k("synergies", "restart_tolerance", "float", 1e-4, "restarts stop once the VAF gains less than this", low=0),
    # ------------------------------------------------------------------------------ submaximal
    _k("submaximal", "muscles", "list[str]", ("RF", "VL", "VM"), "muscles whose mean activation scores a trial"),
    _k("submaximal", "ratio", "float", 0.8, "a trial below this fraction of its subject's best at the angle is sub-maximal",
       low=0, high=1),
    _k("submaximal", "min_trials", "int", 3, "fewest trials at an angle to flag any", low=1),
    # ------------------------------------------------------------------------------ model
    _k("model", "path", "str", "", 'a model file (.osim; "" = the built-in knee)'),
    _k("model", "joint", "str", "knee", "the joint of the task: a coordinate of the model, or knee, ankle, hip, elbow"),
    _k("model", "task", "str", "", 'direction of the task\'s torque, e.g. extension ("" = the joint\'s standard: extension for the knee)'),
    _k("model", "channels", "list[str]", (), "EMG channels of the task (empty: the joint's default channel set)"),
    _k("model", "knee_flexion_deg", "float", None, "held knee flexion (degrees) when the task's joint is the built "
       "leg's ankle or hip (unset: 0, straight)", low=0, high=120),
    _k("model", "angle_sign", "int", None, "a user model's joint other than the knee: +1 if its coordinate grows with "
       "the positive angle, -1 if it falls (unset: +1)", choices=(1, -1)),
    _k("model", "knee_coordinate", "str", None, "a model file's knee coordinate (unset: found by name)"),
    _k("model", "flexion_sign", "int", None, "+1 or -1: the sign of flexion in a model file's coordinate (unset: by its range)",
       choices=(1, -1)),
    _k("model", "hip_flexion_deg", "float", 0.0, "held hip flexion (degrees; 0 = supine)", low=-30, high=120),
    _k("model", "ankle_deg", "float", 0.0, "held ankle angle (degrees; positive = dorsiflexion)", low=-50, high=40),
    _k("model", "mass_kg", "float", None, "body mass (kg) the built-in model is scaled to (unset: the model's)", low=20, high=250),
    _k("model", "thigh_length_m", "float", None, "thigh length (m) of the built-in model (unset: the model's)", low=0.2, high=0.7),
    _k("model", "shank_length_m", "float", None, "shank length (m) of the built-in model (unset: the model's)", low=0.2, high=0.7),
    _k("model", "knee_joint", "str", "gait2392", "the built-in knee: gait2392's moving knee or a pin joint",
       choices=("gait2392", "pin")),
    _k("model", "parameters", "str", None, "a muscle-parameter table for the built-in model (unset: the packaged one)"),
    _k("model", "muscle_map", ("str", "table"), None,
       "which model muscles the EMG channels drive: a TOML file or a table muscle = [channels] (unset: by name)"),
    _k("model", "opensim_files", "bool", True, "write each trial's controls (.sto) and angle (.mot) into OUT/opensim/"),
    # ------------------------------------------------------------------------------ torque
    _k("torque", "method", "str", "static",
       'static (isometric, equilibrated muscles), counter-torque (the paper\'s protocol) or both',
       choices=("static", "counter-torque", "both")),
    _k("torque", "search", "str", "bisection", "counter-torque protocol: how the holding torque is searched",
       choices=("bisection", "ramp")),
    _k("torque", "window_s", "float", 0.05, "counter-torque protocol: simulated time (s) per try", low=0, open_low=True),
    _k("torque", "tolerance_nm", "float", 0.05, "counter-torque protocol: torque tolerance (N·m)", low=0, open_low=True),
    _k("torque", "ramp_step_nm", "float", 10.0, "counter-torque protocol: the ramp's step (N·m)", low=0, open_low=True),
    _k("torque", "max_simulations", "int", 200, "counter-torque protocol: simulations at most", low=1),
    # ------------------------------------------------------------------------------ evolve
    _k("evolve", "solver", "str", "ga", "ga (the paper's), cmaes, static-opt (static optimisation) or space (the solution space)",
       choices=("ga", "cmaes", "static-opt", "space")),
    _k("evolve", "evaluator", "str", "static", "static (isometric torque) or dynamic (forward simulation of a release)",
       choices=("static", "dynamic")),
    _k("evolve", "generations", "int", 20, "generations of the GA (CMA-ES) (the paper: 20)", low=1),
    _k("evolve", "population", "int", 50, "individuals of the GA (CMA-ES) population (the paper: 50)", low=2),
    _k("evolve", "seed", "int", 1, "seed of the first run (each trial's runs seeded from it and the trial's id)", low=0),
    _k("evolve", "max_gene", "bool", True, "the paper's rule: the largest gene of a pattern set to 1"),
    _k("evolve", "n_samples", "int", 500, "space solver: patterns sampled", low=1),
    _k("evolve", "ga_operators", "table", None, "pymoo operators of the GA (crossover, mutation, selection; unset: the paper's)"),
    _k("evolve", "runs", "int", 1, "runs (seeds) per trial (0: no evolved patterns)", low=0),
    _k("evolve", "batched", ("str", "bool"), "auto",
       'every run of a recording in one vectorised GA: "auto" (the static ga without ga_operators), true or false',
       choices=("auto", True, False)),
    # ------------------------------------------------------------------------------ calibration
    _k("calibration", "enabled", "str", "auto", 'auto (on when a recording has a torque in N·m, or normative = true), on or off',
       choices=("auto", "on", "off")),
    _k("calibration", "cv", "str", "leave-one-angle-out", "cross-validation of each subject's calibration",
       choices=("leave-one-angle-out", "leave-one-trial-out", "none")),
    _k("calibration", "normative", "bool", False, "fit the maximal torque-angle curve to Sarabon et al. (2021) per-kg values"),
    _k("calibration", "body_mass_kg", ("float", "table"), None,
       "body mass (kg) for the normative curve, or a table subject = kg (unset: the model's)", low=0, open_low=True),
    _k("calibration", "sex", "str", "male", "the normative values of men or women", choices=("male", "female")),
    _k("calibration", "strength", "str", "groups", "strength scales per muscle group or per muscle", choices=("groups", "muscles")),
    _k("calibration", "lengths", "str", "groups", "fibre and tendon length scales per muscle group or per muscle",
       choices=("groups", "muscles")),
    _k("calibration", "fit_emg", "bool", True, "allow the EMG gains and the shape factor A among the fitted parameters"),
    _k("calibration", "parameters", "str", "auto",
       'the parameters fitted: "auto" (the richest set the trials support, at least 3 trials per parameter) or a set',
       choices=("auto", "strength+lengths+gains+shape", "strength+lengths+gains", "strength+lengths",
                "strength+gains+shape", "strength+gains", "strength")),
    _k("calibration", "gains", "str", "relative",
       "EMG gains relative to each group's reference channel (RF, ST, MG), or absolute (one per channel)",
       choices=("relative", "absolute")),
    _k("calibration", "groups", "list[str]", "auto",
       'muscle groups calibrated: "auto" (those the trials load) or a list of quadriceps, hamstrings, triceps_surae',
       also=("auto",)),
    # ------------------------------------------------------------------------------ report
    _k("report", "localisation_figures", "int", 4, "recordings whose trial-localisation figure is open in the report (the rest drawn when opened)", low=0),
    _k("report", "dpi", "int", 80, "resolution of the PNG figures: the calibration and closed-loop pictures in the report, and the files of figures = png (dots per inch)", low=10, high=600),
    _k("report", "leg_picture", "bool", True, "draw the leg at the strongest trial"),
    _k("report", "figures", "str", "browser",
       "how the figures are made: drawn by the reader's browser from the run's data (browser), or also written as files (png, svg)",
       choices=("browser", "png", "svg")),
    # ------------------------------------------------------------------------------ closed_loop
    _k("closed_loop", "enabled", "bool", False, "run the closed loop"),
    _k("closed_loop", "angles", "list[float]", None, "knee flexion angles (degrees) to fit (unset: every angle of the study)",
       low=-360, high=360),
    _k("closed_loop", "scope", "str", "all", "fit the mean activations of all subjects, or each subject's",
       choices=("all", "subject")),
    _k("closed_loop", "inputs", "list[str]", ("RF", "VL", "VM", "ST", "BF", "MG", "TA"),
       "the fitted inputs: muscles, groups (quadriceps, vasti, hamstrings) or the circuit's named inputs; all others 0"),
    _k("closed_loop", "duration_s", "float", 0.4, "seconds each closed-loop hold lasts, at least the 200 ms its "
       "activations are averaged over", low=0.2, high=600),
    _k("closed_loop", "step_ms", "float", 5.0, "lockstep of NEST and OpenSim (ms, on NEST's grid)", low=1, high=20,
       multiple_of=0.1),
    _k("closed_loop", "evaluations", "int", 400, "bound on the closed-loop runs per angle (the fit stops on ftol/xtol)",
       low=8, high=100_000),
    _k("closed_loop", "ftol", "float", 1e-3, "stop when an iteration lowers the squared error by less than this fraction",
       low=1e-8, high=0.1),
    _k("closed_loop", "xtol", "float", 1e-3, "stop when an iteration moves the inputs by less than this fraction",
       low=1e-8, high=0.1),
    _k("closed_loop", "workers", "int", 0, "worker processes of the closed loop (one NEST kernel each); 0: the cores",
       low=0, high=256),
    _k("closed_loop", "seed", "int", 1, "NEST's seed (one for every run)", low=0, high=2**31 - 2),
    _k("closed_loop", "afferents", "bool", True, "false fits with the feedback cut"),
    _k("closed_loop", "circuit", "str", "", 'a circuit TOML file ("" = the packaged one)'),
    _k("closed_loop", "across_angles", "list[float]", (), "hold the drive fitted at across_fit_angle at these angles, "
       "afferents on and off (empty: off)", low=-360, high=360),
    _k("closed_loop", "across_fit_angle", "float", None, "knee angle (degrees) of the across-angles fit; required "
       "with across_angles", low=-360, high=360),
    _k("closed_loop", "across_spindle_reference", "str", "optimal", "the spindles' reference length of the "
       "across-angles experiment", choices=("optimal", "start", "circuit")),
)

#: (section, key) -> :class:`Key`, in the order of the schema.
KEYS: dict[tuple[str, str], Key] = {(key.section, key.name): key for key in _SCHEMA}

#: Options a study configuration does not take, with what to use instead.
RENAMED: dict[tuple[str, str], str] = {
    ("reading", "subject"): "use [reading] subjects (one subject name, a table file = subject, or the path of a "
                            "CSV file, subject or TOML table)",
}


def section_keys(section: str) -> list[Key]:
    """The keys of one section, in the schema's order."""
    return [key for key in _SCHEMA if key.section == section]


def default(section: str, name: str):
    """The default of ``[section] name`` (a list as a tuple, so it can be a function default)."""
    return KEYS[section, name].default


def _plain(value):
    """A default as a configuration value: tuples as lists (TOML arrays)."""
    return list(value) if isinstance(value, tuple) else value


def defaults() -> dict[str, dict]:
    """Every section with every key at its default (a fresh dict of plain values)."""
    return {section: {key.name: _plain(key.default) for key in section_keys(section)} for section in SECTIONS}


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _kind_matches(kind: str, value) -> bool:
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "float":
        return _is_number(value)
    if kind == "str":
        return isinstance(value, str)
    if kind == "list[str]":
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    if kind in ("list[float]", "band"):
        return isinstance(value, list) and all(_is_number(v) for v in value)
    if kind == "table":
        return isinstance(value, dict)
    raise ValueError(f"unknown kind {kind!r}")


_KIND_WORDS = {"bool": "true or false", "int": "a whole number", "float": "a number", "str": "a string",
               "list[str]": "a list of strings", "list[float]": "a list of numbers",
               "band": "two frequencies [low, high] in Hz", "table": "a table"}


def _in_range(key: Key, number: float) -> bool:
    if key.low is not None and (number < key.low or (key.open_low and number == key.low)):
        return False
    return not (key.high is not None and (number > key.high or (key.open_high and number == key.high)))


def check(section: str, name: str, value):
    """``value`` for ``[section] name`` as the configuration holds it (tuples as lists), or a
    ValueError whose message is one line: the key and the problem."""
    key = KEYS[section, name]
    where = key.where
    if isinstance(value, tuple):
        value = list(value)
    if value is None:
        if key.unset:
            return None
        raise ValueError(f"{where} must be set (it has no unset value; its default is {_plain(key.default)!r})")
    if key.choices is not None:
        if not any(value == choice and type(value) is type(choice) for choice in key.choices):  # true is not 1
            allowed = ", ".join(repr(choice) for choice in key.choices)
            raise ValueError(f"{where}: allowed values are {allowed}, but got {value!r} instead")
        return value
    if any(value == extra and type(value) is type(extra) for extra in key.also):
        return value
    kinds = key.kinds
    if not any(_kind_matches(kind, value) for kind in kinds):
        words = " or ".join(_KIND_WORDS[kind] for kind in kinds) + "".join(f" or {extra!r}" for extra in key.also)
        raise ValueError(f"{where} must be {words}, got {value!r}")
    numbers = [value] if _is_number(value) else value if isinstance(value, list) and not (
        "list[str]" in kinds and all(isinstance(v, str) for v in value)) else []
    for number in numbers:
        if isinstance(number, float) and not math.isfinite(number):
            raise ValueError(f"{where} must be finite, got {value!r}")
        if not _in_range(key, number):
            raise ValueError(f"{where} must {'lie in ' if key.range_text()[0] in '[(' else 'be '}{key.range_text()}, "
                             f"got {value!r}")
        if key.multiple_of is not None and abs(number / key.multiple_of - round(number / key.multiple_of)) > 1e-9:
            raise ValueError(f"{where} must be a multiple of {key.multiple_of:g}, got {value!r}")
    if "band" in kinds and isinstance(value, list):
        if len(value) != 2 or not value[0] < value[1]:
            raise ValueError(f"{where} must be two frequencies [low, high] with low < high, got {value!r}")
    if isinstance(value, dict) and "float" in kinds:  # a table of numbers (subject = kg)
        for entry, number in value.items():
            if not _is_number(number) or not math.isfinite(number) or not _in_range(key, number):
                raise ValueError(f"{where}: {entry} = {number!r} must be a number {key.range_text()}")
    return value
