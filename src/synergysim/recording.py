"""The one data type of the pipeline: a :class:`Recording`, and a :class:`Study` of them.

Conventions (the same everywhere in synergysim):

- EMG samples are stored channels x samples, float64, in **volts**; the file's own unit is kept in
  ``metadata['emg_unit_in_file']``.
- Muscle names are canonical: ``RF VL VM ST BF MG TA`` (see :data:`CANONICAL_MUSCLES`) and the
  other surface-EMG channels ``LG SOL PL GMAX BB BRA BR TB`` (:data:`SURFACE_CHANNELS`); any other
  muscle keeps the name the file gave it.
- The knee angle is flexion in **degrees**, 0 = straight leg, positive = flexed.
- Torque is in **N·m**, knee extension positive; a torque or force the file gives no unit for is
  kept with the unit ``"unscaled"``.
- EMG beyond ±10 V (:data:`MAX_EMG_V`) or not finite is refused (a wrong unit or a corrupt file).
- ``metadata['warnings']`` (:attr:`Recording.warnings`) lists what a reader kept, assumed or did
  not use that the user should know of.

This module knows nothing about file formats (see :mod:`synergysim.io`) or processing.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from synergysim.errors import InputError

#: The muscles of the paper's model, in the paper's order (Feldotto et al. 2022, Sec. 3.2).
CANONICAL_MUSCLES: tuple[str, ...] = ("RF", "VL", "VM", "ST", "BF", "MG", "TA")

#: The documented surface-EMG channels (SENIAM electrode sites; Hermens et al. 2000), the
#: paper's seven first. Each drives its own muscle and, by the default rule of
#: :mod:`synergysim.model.muscle_map`, the muscles no electrode reaches that act with it.
SURFACE_CHANNELS: tuple[str, ...] = CANONICAL_MUSCLES + ("LG", "SOL", "PL", "GMAX", "BB", "BRA", "BR", "TB")

#: Long names of the surface-EMG channels.
MUSCLE_LONG_NAMES: dict[str, str] = {
    "RF": "rectus femoris",
    "VL": "vastus lateralis",
    "VM": "vastus medialis",
    "ST": "semitendinosus",
    "BF": "biceps femoris (long head)",
    "MG": "medial gastrocnemius",
    "TA": "tibialis anterior",
    "LG": "lateral gastrocnemius",
    "SOL": "soleus",
    "PL": "peroneus (fibularis) longus",
    "GMAX": "gluteus maximus",
    "BB": "biceps brachii (both heads)",
    "BRA": "brachialis",
    "BR": "brachioradialis",
    "TB": "triceps brachii (its three heads)",
}

#: Largest EMG magnitude accepted, volts: surface EMG is a few millivolts, and no EMG amplifier or
#: analog-to-digital converter puts out more than ±10 V; a larger value is a wrong unit or a corrupt file.
MAX_EMG_V: float = 10.0

#: Below this EMG sampling rate the 20-450 Hz surface-EMG band cannot be represented
#: (Nyquist at 450 Hz; SENIAM recommends >= 1000 Hz, Merletti & Parker 2004).
MIN_EMG_RATE_HZ: float = 900.0

# What files and models call the canonical muscles. Keys are normalised with
# :func:`_normalise_label` (lower case, accents and punctuation stripped, single spaces).
_ALIASES: dict[str, tuple[str, ...]] = {
    "RF": (
        "rf", "rectus femoris", "rectus", "recto femoral", "recto femoris", "rect fem", "rect fem r",
        "rect fem l", "recfem", "recfem r", "recfem l", "rec fem", "emg recto femoral",
        "emg rectus femoris", "rectfem", "rectus femoris r", "rectus femoris l",
    ),
    "VL": (
        "vl", "vastus lateralis", "vasto lateral", "vas lat", "vas lat r", "vas lat l", "vaslat",
        "vaslat r", "vaslat l", "emg vastus lateralis", "emg vasto lateral", "vastus lat",
    ),
    "VM": (
        "vm", "vastus medialis", "vasto medial", "vasto medial", "vas med", "vas med r",
        "vas med l", "vasmed", "vasmed r", "vasmed l", "emg vasto medial", "emg vastus medialis",
        "vastus med",
    ),
    "ST": (
        "st", "se", "semitendinosus", "semitendinoso", "semiten", "semiten r", "semiten l",
        "semitend", "emg semitendinoso", "emg semitendinosus", "semi tendinosus",
    ),
    "BF": (
        "bf", "biceps femoris", "biceps femoral", "bicep femoral", "biceps femoris long head",
        "bifemlh", "bifemlh r", "bifemlh l", "bflh", "bflh r", "bflh l", "bf lh", "emg bicep femoral",
        "emg biceps femoral", "emg biceps femoris", "biceps femoris lh",
    ),
    "MG": (
        "mg", "medial gastrocnemius", "gastrocnemius medialis", "gastroc med", "med gas",
        "med gas r", "med gas l", "gasmed", "gasmed r", "gasmed l", "gm", "emg medial gastrocnemius",
        "gastrocnemius medial", "gastrocnemius",
    ),
    "TA": (
        "ta", "tibialis anterior", "tibial anterior", "tib ant", "tib ant r", "tib ant l", "tibant",
        "tibant r", "tibant l", "emg tibialis anterior", "emg tibial anterior",
    ),
    "LG": (
        "lg", "lateral gastrocnemius", "gastrocnemius lateralis", "gastrocnemius lateral", "gastroc lat",
        "lat gas", "lat gas r", "lat gas l", "latgas", "gaslat", "gaslat r", "gaslat l",
        "emg lateral gastrocnemius",
    ),
    "SOL": ("sol", "soleus", "soleo", "soleus r", "soleus l", "emg soleus"),
    "PL": (
        "pl", "peroneus longus", "peroneo largo", "fibularis longus", "per long", "per long r", "per long l",
        "perlong", "perlong r", "perlong l", "emg peroneus longus",
    ),
    "GMAX": ("gmax", "gluteus maximus", "glut max", "glutmax", "glmax", "gluteo mayor", "emg gluteus maximus"),
    "BB": ("bb", "biceps brachii", "bic brachii", "emg biceps brachii"),
    "BRA": ("bra", "brachialis", "emg brachialis"),
    "BR": ("br", "brd", "brachioradialis", "brachiorad", "emg brachioradialis"),
    "TB": ("tb", "triceps brachii", "emg triceps brachii"),
}


def _normalise_label(label: str) -> str:
    text = unicodedata.normalize("NFKD", str(label)).encode("ascii", "ignore").decode()
    text = re.sub(r"[^a-z0-9]+", " ", text.lower()).strip()
    # drop trailing unit annotations such as "(mV)" and channel numbers such as "emg 1 rf"
    text = re.sub(r"\b(mv|uv|v|volts?|millivolts?)$", "", text).strip()
    return text


MUSCLE_ALIASES: dict[str, str] = {
    _normalise_label(alias): name for name, aliases in _ALIASES.items() for alias in aliases
}


def canonical_muscle_name(label: str) -> str | None:
    """The canonical name (``RF`` ...) for a label found in a file or model, or None if unknown.

    >>> canonical_muscle_name("Recto Femoral"), canonical_muscle_name("rect_fem_r")
    ('RF', 'RF')
    >>> canonical_muscle_name("EMG Semitendinoso"), canonical_muscle_name("Knee angle") is None
    ('ST', True)
    """
    return MUSCLE_ALIASES.get(_normalise_label(label))


@dataclass
class AuxSignal:
    """A slower or non-EMG signal recorded beside the EMG.

    ``name`` is one of ``knee_angle`` (degrees of flexion, 0 = straight), ``torque`` (N·m, extension
    positive), ``force`` (N) or the file's own label; ``data`` is 1-D; ``rate_hz`` its own rate.
    """

    name: str
    data: np.ndarray
    rate_hz: float
    unit: str

    @property
    def duration_s(self) -> float:
        return len(self.data) / self.rate_hz

    def times(self) -> np.ndarray:
        """Sample times in seconds from the start of the recording."""
        return np.arange(len(self.data)) / self.rate_hz


@dataclass(frozen=True)
class Event:
    """A marker in time (seconds from the start of the recording), e.g. a trial onset."""

    name: str
    time_s: float


@dataclass
class Recording:
    """EMG of several muscles, with the signals, events and metadata recorded beside it.

    Parameters
    ----------
    emg : ndarray, shape (n_channels, n_samples)
        EMG in volts.
    rate_hz : float
        EMG sampling rate in Hz (no default: it always comes from the file or the user).
    muscles : sequence of str
        Canonical muscle name of each channel (same order as ``emg`` rows).
    aux : dict of str to AuxSignal, optional
        Knee angle, torque, force ... each at its own rate.
    events : list of Event, optional
    subject, knee_angle_deg, position : optional
        The condition: participant id, the condition's angle of the task's joint in degrees (the
        knee: flexion, 0 = straight; :mod:`synergysim.task`; the model checks its range), and the
        position/condition label (e.g. ``supine``).
    source : path, optional
        The file it was read from (used in error messages).
    format : str
        Reader that produced it (``leeds-csv``, ``uci``, ``spike2``, ``c3d``, ``edf``, ``csv``,
        ``synthetic``).
    metadata : dict
        Anything else the file said (units in the file, channel labels, ...).
    history : list of str
        The processing applied so far, one entry per step.

    Examples
    --------
    >>> emg = np.zeros((2, 2000))
    >>> rec = Recording(emg=emg, rate_hz=2000.0, muscles=("RF", "VL"), subject="p1", knee_angle_deg=60)
    >>> rec.duration_s, rec.channel("VL").shape
    (1.0, (2000,))
    >>> Recording(emg=emg, rate_hz=500.0, muscles=("RF", "VL"), source="p1_60deg.csv")
    Traceback (most recent call last):
    ...
    synergysim.errors.InputError: p1_60deg.csv: EMG sampling rate 500 Hz is below 900 Hz, too low for the 20-450 Hz surface-EMG band
    >>> rec.require_muscles(["RF", "ST"])
    Traceback (most recent call last):
    ...
    synergysim.errors.InputError: required muscle(s) missing: ST
    """

    emg: np.ndarray
    rate_hz: float
    muscles: tuple[str, ...]
    aux: dict[str, AuxSignal] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    subject: str | None = None
    knee_angle_deg: float | None = None
    position: str | None = None
    source: Path | None = None
    format: str = "unknown"
    metadata: dict = field(default_factory=dict)
    history: list[str] = field(default_factory=list)

    def __post_init__(self):
        self.emg = np.asarray(self.emg, dtype=float)
        self.muscles = tuple(self.muscles)
        self.rate_hz = float(self.rate_hz)
        if self.source is not None:
            self.source = Path(self.source)
        where = self.source
        if self.emg.ndim != 2:
            raise InputError(where, f"EMG must be channels x samples, got an array of shape {self.emg.shape}")
        if self.emg.shape[0] != len(self.muscles):
            raise InputError(where, f"{self.emg.shape[0]} EMG channels but {len(self.muscles)} muscle names")
        if len(set(self.muscles)) != len(self.muscles):
            raise InputError(where, f"muscle names repeat: {', '.join(self.muscles)}")
        if self.emg.shape[1] < 2:
            raise InputError(where, "the recording has no EMG samples")
        if not np.isfinite(self.rate_hz) or self.rate_hz <= 0:
            raise InputError(where, f"impossible EMG sampling rate {self.rate_hz} Hz")
        if self.rate_hz < MIN_EMG_RATE_HZ:
            raise InputError(
                where,
                f"EMG sampling rate {self.rate_hz:g} Hz is below {MIN_EMG_RATE_HZ:g} Hz, too low for "
                "the 20-450 Hz surface-EMG band",
            )
        bad = ~np.isfinite(self.emg)
        if bad.any():
            row = int(np.argmax(bad.any(axis=1)))
            sample = int(np.argmax(bad[row]))
            raise InputError(where, f"EMG channel {self.muscles[row]} has {int(bad.sum())} NaN or infinite samples "
                             f"(the first, {self.emg[row, sample]}, at {sample / self.rate_hz:.4f} s)")
        peaks = np.abs(self.emg).max(axis=1)
        if (peaks > MAX_EMG_V).any():
            row = int(np.argmax(peaks))
            sample = int(np.argmax(np.abs(self.emg[row])))
            raise InputError(where, f"EMG channel {self.muscles[row]} reaches {self.emg[row, sample]:g} V at "
                             f"{sample / self.rate_hz:.4f} s (sample {sample}), beyond the ±{MAX_EMG_V:g} V any EMG "
                             "amplifier puts out: a wrong unit or a corrupt value")
        for name, signal in self.aux.items():
            data = np.asarray(signal.data, dtype=float)
            if data.size and not np.isfinite(data).all():
                sample = int(np.argmax(~np.isfinite(data)))
                raise InputError(where, f"signal {name} has the value {data[sample]} (sample {sample})")
        if self.knee_angle_deg is not None:  # the condition's angle of the task's joint; the model checks its range
            angle = float(self.knee_angle_deg)
            if not (np.isfinite(angle) and -180.0 <= angle <= 180.0):
                raise InputError(where, f"impossible angle of the condition: {angle:g} degrees (a joint angle lies "
                                        "in -180 to 180)")
            self.knee_angle_deg = angle

    @property
    def n_samples(self) -> int:
        return self.emg.shape[1]

    @property
    def warnings(self) -> list[str]:
        """What the reader kept, assumed or did not use that the user should know of
        (``metadata['warnings']``); commands print them, tables and the report carry them."""
        return list(self.metadata.get("warnings", []))

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.rate_hz

    def times(self) -> np.ndarray:
        """EMG sample times in seconds from the start of the recording."""
        return np.arange(self.n_samples) / self.rate_hz

    def channel(self, muscle: str) -> np.ndarray:
        """The EMG of one muscle (volts); raises :class:`InputError` if it was not recorded."""
        if muscle not in self.muscles:
            raise InputError(self.source, f"muscle {muscle} was not recorded (have {', '.join(self.muscles)})")
        return self.emg[self.muscles.index(muscle)]

    def require_muscles(self, muscles) -> None:
        """Raise :class:`InputError` naming the muscles of ``muscles`` this recording lacks."""
        missing = [m for m in muscles if m not in self.muscles]
        if missing:
            raise InputError(self.source, f"required muscle(s) missing: {', '.join(missing)}")

    def with_emg(self, emg: np.ndarray, step: str, **changes) -> "Recording":
        """A copy with new EMG samples and ``step`` appended to the processing history."""
        return replace(self, emg=emg, history=[*self.history, step], **changes)

    def summary(self) -> dict:
        """What was read, as plain JSON-able values (used by ``synergysim info``)."""
        return {
            "source": None if self.source is None else str(self.source),
            "format": self.format,
            "muscles": list(self.muscles),
            "emg_rate_hz": self.rate_hz,
            "n_samples": self.n_samples,
            "duration_s": round(self.duration_s, 6),
            "aux": [
                {"name": a.name, "rate_hz": a.rate_hz, "unit": a.unit, "n_samples": len(a.data)}
                for a in self.aux.values()
            ],
            "events": [{"name": e.name, "time_s": e.time_s} for e in self.events],
            "subject": self.subject,
            "knee_angle_deg": self.knee_angle_deg,
            "position": self.position,
            "warnings": self.warnings,
        }


@dataclass
class Study:
    """A set of recordings with their conditions, and the files that could not be read.

    ``failures`` is a list of ``(path, reason)`` for files found in the study folder that were
    skipped because they could not be read.
    """

    recordings: list[Recording]
    root: Path | None = None
    failures: list[tuple[str, str]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.recordings)

    def __iter__(self):
        return iter(self.recordings)

    @property
    def subjects(self) -> list[str]:
        return sorted({r.subject for r in self.recordings if r.subject is not None})

    @property
    def angles(self) -> list[float]:
        return sorted({r.knee_angle_deg for r in self.recordings if r.knee_angle_deg is not None})

    @property
    def positions(self) -> list[str]:
        return sorted({r.position for r in self.recordings if r.position is not None})

    def conditions(self):
        """One row per recording: subject, knee_angle_deg, position, source (a DataFrame)."""
        import pandas as pd

        return pd.DataFrame(
            [
                {
                    "subject": r.subject,
                    "knee_angle_deg": r.knee_angle_deg,
                    "position": r.position,
                    "source": None if r.source is None else str(r.source),
                }
                for r in self.recordings
            ],
            columns=["subject", "knee_angle_deg", "position", "source"],
        )

    def summary(self) -> dict:
        return {
            "root": None if self.root is None else str(self.root),
            "n_recordings": len(self.recordings),
            "subjects": self.subjects,
            "angles_deg": self.angles,
            "positions": self.positions,
            "muscles": sorted({m for r in self.recordings for m in r.muscles}, key=_muscle_order),
            "failures": [{"source": s, "reason": why} for s, why in self.failures],
        }


def _muscle_order(name: str):
    return (CANONICAL_MUSCLES.index(name), "") if name in CANONICAL_MUSCLES else (len(CANONICAL_MUSCLES), name)
