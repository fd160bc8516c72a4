"""The study configuration: every parameter of every stage, with defaults, from TOML and back.

A configuration is a plain ``dict`` of sections (``dict`` of option -> value). Each section feeds
one stage of the pipeline; the unit cache keys on the sections a unit depends on, so changing an
option invalidates only the units of that stage and those after it.

Defaults come from two places: the study's own options below (:data:`OWN_DEFAULTS`), and the
keyword-only parameters (with their defaults) of the stage functions themselves, read from their
signatures, so the written-back ``config.toml`` lists every parameter the stages accept.

>>> config = load_config(None, overrides={"evolve": {"generations": 5}})
>>> config["evolve"]["generations"], config["activations"]["method"]
(5, 'paper')
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import inspect
import json
import math
import tomllib
from pathlib import Path

from synergysim.calibration.normative import SEXES
from synergysim.calibration.parameters import GROUPINGS
from synergysim.calibration.validation import CV_SCHEMES
from synergysim.emg.activations import METHODS as ACTIVATION_METHODS
from synergysim.errors import InputError
from synergysim.evolve import EVALUATORS, SOLVERS
from synergysim.protocol import COUNTER_TORQUE_SEARCHES, TORQUE_METHODS
from synergysim.study.calibration import CALIBRATION_DEFAULTS, ENABLED_CHOICES

#: The study's own options per section (stage functions add their keyword parameters to these).
OWN_DEFAULTS: dict[str, dict] = {
    # reading: passed to synergysim.io.read for every file of the study; torque_nm_per_unit
    # calibrates a torque channel whose file gives no unit (Spike2's k_torque, N·m per file unit;
    # negative for a flexion-positive channel); subjects: the recordings' subject over the path's
    # participant folder (p1, p2, ...), one name for all, a table file = subject for the files it
    # names, or the path of a CSV (file, subject) or TOML table; it groups recordings whose path
    # names no participant (synergysim.io.study.place_recording); sheet, columns, rate_hz for
    # Excel workbooks (each sheet a recording, file.xlsx[Sheet], unless sheet names one) and
    # headerless or untimed files
    "reading": {"torque_nm_per_unit": None, "subjects": None, "sheet": None, "columns": None, "rate_hz": None},
    # trial localisation: synergysim.emg.localise_trials (the paper: 6 trials per recording);
    # from_signals: a recording without rest takes its trials from start/end events or the
    # torque/force plateaus (the trials table's localised_from says which)
    "trials": {"n_trials": 6},
    # activations: synergysim.emg.compute_activations; method "paper" (Feldotto et al. 2022,
    # frequency-weighted amplitude below a study-wide cut-off) or "standard" (SENIAM envelope);
    # reference_muscle "default" (RF for the paper) or another muscle (the paper's method without
    # RF, e.g. "VL"); clip = false rescales a subject whose largest ratio exceeds 1 instead of
    # clipping (the clipped counts per muscle are in OUT/clipping)
    "activations": {"method": "paper"},
    # muscle-angle correlations: synergysim.emg.muscle_angle_correlations
    "correlations": {},
    # synergies: NMF of the activation table (VAF >= 90 % chooses the number, issue 3)
    "synergies": {"vaf_threshold": 0.9},
    # sub-maximal trials flagged from the knee torques (the paper's Fig. 9)
    "submaximal": {},
    # the knee model: synergysim.model.build_knee_model, or a user model file (path; "" = built-in);
    # muscle_map: which model muscles the EMG channels drive (a TOML file, or a table
    # muscle = [channels]) where the default rule is not wanted; opensim_files: write each trial's
    # controls (.sto) and knee angle (.mot) into OUT/opensim/
    "model": {"path": "", "hip_flexion_deg": 0.0, "ankle_deg": 0.0, "muscle_map": None, "opensim_files": True},
    # knee torque per trial: "static" (isometric, equilibrateMuscles) or "counter-torque"
    # (the paper's protocol) or "both"
    # (the counter-torque protocol's own options join from its signature: search, window_s, ...)
    "torque": {"method": "static"},
    # evolved patterns per trial (the paper's GA: 20 generations; population 50, issue 5);
    # batched: every run of a recording's trials in one vectorised GA (synergysim.evolve.
    # evolve_trials_batched: the paper's GA on arrays, each run its own random stream, so not the
    # pymoo runs' patterns but their distribution, tests/evolve/test_batched.py); "auto" batches the
    # ga with the static evaluator and no ga_operators, true requires it, false runs pymoo per run
    "evolve": {"solver": "ga", "evaluator": "static", "generations": 20, "population": 50, "seed": 1, "runs": 1,
               "batched": "auto"},
    # calibration against the dynamometer (synergysim.study.calibration, issue 10): "auto" when a
    # recording has a torque in N·m (or normative = true), else off, so a study without a torque
    # runs as before; cv "leave-one-angle-out", "leave-one-trial-out" or "none"; normative: fit
    # the maximal torque-angle curve to Sarabon et al. (2021) per-kg values for body_mass_kg (a
    # number or a table subject = kg; unset: the model's mass) and sex; strength/lengths "groups"
    # or "muscles"; fit_emg: fit the EMG gains and the shape factor A
    "calibration": dict(CALIBRATION_DEFAULTS),
    # the HTML report: how many recordings get a trial-localisation figure inline (the rest are
    # listed with a link to figures/), figure resolution, whether to draw the leg picture
    "report": {"localisation_figures": 4, "dpi": 80, "leg_picture": True},
    # the closed loop (synergysim.study.closed_loop_stage, issue 11): off unless enabled; the
    # descending drive fitted per angle to the activations, and a hold with it
    "closed_loop": {"enabled": False},
}

#: Allowed values of the enumerated options, checked when the configuration is read (each list is
#: the one of the package that owns the option; ``"both"`` torque methods is the study's own).
CHOICES: dict[tuple[str, str], tuple] = {
    ("activations", "method"): ACTIVATION_METHODS,
    ("torque", "method"): (*TORQUE_METHODS, "both"),
    ("torque", "search"): COUNTER_TORQUE_SEARCHES,
    ("evolve", "evaluator"): EVALUATORS,
    ("evolve", "solver"): SOLVERS,
    ("correlations", "method"): ("pearson", "spearman"),
    ("calibration", "enabled"): ENABLED_CHOICES,
    ("calibration", "cv"): CV_SCHEMES,
    ("calibration", "sex"): SEXES,
    ("calibration", "strength"): GROUPINGS,
    ("calibration", "lengths"): GROUPINGS,
    ("closed_loop", "scope"): ("all", "subject"),
    ("evolve", "batched"): ("auto", True, False),
}

#: Stage functions whose keyword parameters (and defaults) join a section:
#: section -> [(module, function, parameters not taken from the config), ...].
STAGE_FUNCTIONS: dict[str, list[tuple[str, str, frozenset]]] = {
    # (subject: a run places each file by its path; recordings are grouped by [reading] subjects)
    "reading": [("synergysim.io", "read", frozenset({"path", "mapping", "rate_hz", "fmt", "unit", "options", "subject"}))],
    "trials": [("synergysim.emg.trials", "locate_activity", frozenset({"emg", "rate_hz"})),
               ("synergysim.emg.trials", "localise_trials", frozenset({"recording"}))],
    "activations": [("synergysim.emg.activations", "compute_activations",
                     frozenset({"recordings", "trials", "n_trials", "params", "mvc", "localisation", "quality"}))],
    "correlations": [("synergysim.emg.analysis", "muscle_angle_correlations", frozenset({"table"}))],
    "synergies": [("synergysim.synergies", "sweep_synergies", frozenset({"X", "x", "data", "matrix"}))],
    "submaximal": [("synergysim.emg.analysis", "flag_submaximal", frozenset({"table", "table_or_torques", "torques", "value"}))],
    "model": [("synergysim.model", "build_knee_model", frozenset())],
    "torque": [("synergysim.protocol", "counter_torque_protocol", frozenset({"model", "angle_deg", "activations"}))],
    "evolve": [("synergysim.evolve", "evolve_activations",
                frozenset({"torque_function", "angle_deg", "target_torque_nm", "natural_activations", "release"}))],
    "closed_loop": [("synergysim.study.closed_loop_stage", "closed_loop_tables", frozenset({"progress"}))],
}

#: Options a study configuration does not take, with what to use instead.
RENAMED: dict[tuple[str, str], str] = {
    ("reading", "subject"): "use [reading] subjects (one subject name, a table file = subject, or the path of a "
                            "CSV file, subject or TOML table)",
}

_SIMPLE = (bool, int, float, str)


def _signature_defaults(section: str) -> dict:
    """Keyword parameters (with TOML-able or None defaults) of the stage function of ``section``."""
    defaults = {}
    for module_name, function_name, skip in STAGE_FUNCTIONS.get(section, ()):
        try:
            function = getattr(importlib.import_module(module_name), function_name)
            signature = inspect.signature(function)
        except (ImportError, AttributeError, TypeError, ValueError):
            continue
        defaults.update(_keyword_defaults(signature, skip))
    return defaults


def _keyword_defaults(signature, skip) -> dict:
    defaults = {}
    for name, parameter in signature.parameters.items():
        if name in skip or parameter.kind in (parameter.VAR_POSITIONAL, parameter.VAR_KEYWORD):
            continue
        if parameter.default is inspect.Parameter.empty:
            continue
        value = parameter.default
        if isinstance(value, tuple):
            value = list(value)
        if value is None or isinstance(value, _SIMPLE) or (
            isinstance(value, list) and all(isinstance(v, _SIMPLE) for v in value)
        ):
            defaults[name] = value
    return defaults


def default_config() -> dict:
    """Every option of every section with its default (stage function defaults included)."""
    config = {}
    for section, own in OWN_DEFAULTS.items():
        merged = _signature_defaults(section)
        merged.update(copy.deepcopy(own))
        config[section] = merged
    return config


def _check_value(source, section: str, key: str, value, default):
    where = f"[{section}] {key}"
    if (section, key) in CHOICES:
        choices = CHOICES[(section, key)]
        if not any(value == choice and type(value) is type(choice) for choice in choices):  # true is not 1
            allowed = ", ".join(repr(a) for a in choices)
            raise InputError(source, f"{where}: allowed values are {allowed}, but got {value!r} instead")
        return value
    if default is None or value is None:
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise InputError(source, f"{where} must be true or false, got {value!r}")
    elif isinstance(default, (int, float)) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            if not (isinstance(value, str) and key == "n_trials"):  # n_trials may be "auto"
                raise InputError(source, f"{where} must be a number, got {value!r}")
        elif isinstance(value, float) and not math.isfinite(value):
            raise InputError(source, f"{where} must be finite, got {value!r}")
    elif isinstance(default, str) and not isinstance(value, str):
        raise InputError(source, f"{where} must be a string, got {value!r}")
    return value


def merge_config(base: dict, changes: dict, *, source="config") -> dict:
    """``base`` with the options of ``changes`` set; unknown sections or options raise InputError."""
    merged = copy.deepcopy(base)
    for section, options in (changes or {}).items():
        if section not in merged:
            raise InputError(source, f"unknown section [{section}]; sections are {', '.join(merged)}")
        if not isinstance(options, dict):
            raise InputError(source, f"[{section}] must be a table of options, got {options!r}")
        for key, value in options.items():
            if key not in merged[section] and (section, key) in RENAMED:
                raise InputError(source, f"unknown option [{section}] {key}; {RENAMED[(section, key)]}")
            if key not in merged[section]:
                known = ", ".join(sorted(merged[section])) or "(none)"
                raise InputError(source, f"unknown option [{section}] {key}; allowed options are {known}")
            if isinstance(value, tuple):
                value = list(value)
            merged[section][key] = _check_value(source, section, key, value, base[section][key])
    return merged


def load_config(path=None, *, overrides: dict | None = None) -> dict:
    """The full configuration: defaults, then the TOML file at ``path`` (if any), then ``overrides``.

    Raises :class:`InputError` naming the file for unreadable TOML, unknown sections or options,
    and values of the wrong type.
    """
    config = default_config()
    if path is not None:
        path = Path(path)
        try:
            text = path.read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError) as error:
            raise InputError(path, f"cannot read the configuration: {getattr(error, 'strerror', None) or error}") from None
        try:
            document = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise InputError(path, f"not valid TOML: {error}") from None
        config = merge_config(config, document, source=path)
    if overrides:
        config = merge_config(config, overrides, source="options")
    return config


def as_config(config) -> dict:
    """A full configuration from None, a path to TOML, or a (partial) dict of sections."""
    if config is None:
        return default_config()
    if isinstance(config, (str, Path)):
        return load_config(config)
    if isinstance(config, dict):
        return merge_config(default_config(), config, source="config")
    raise InputError("config", f"expected a TOML path or a dict of sections, got {type(config).__name__}")


def section_hash(config: dict, *sections: str) -> str:
    """sha256 of the named sections (canonical JSON), the part of a unit's cache key from the config."""
    part = {name: config.get(name, {}) for name in sections}
    text = json.dumps(part, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):  # an inline table (a [model] muscle_map given as muscle = [channels])
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} as TOML")


def to_toml(config: dict) -> str:
    """The configuration as TOML text (options without a value are written as comments)."""
    lines = ["# synergysim study configuration: every option of every stage (defaults included)"]
    for section, options in config.items():
        lines.append("")
        lines.append(f"[{section}]")
        for key, value in options.items():
            if value is None:
                lines.append(f"# {key} = (not set)")
            else:
                lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"
