"""Read a study folder in the Leeds layout into a :class:`~synergysim.recording.Study`.

Two layouts (Feldotto et al. 2022 data; the lab's folder convention)::

    <root>/<Position>/<Internal Knee Angle>/<Participant>/<file>.csv    e.g. Supine/60deg/p1/p1_60deg.csv
    <root>/<Position>/<Participant>/<Internal Knee Angle>/<file>.csv    e.g. Supine/p1/60deg/p1_60deg.csv

Participants are ``p1``, ``p2``, ...; angle folders ``60deg``, ``60``, ``60 deg``; file names carry
``_<angle>deg``. The "internal knee angle" of the folders is knee flexion, 0 = straight leg, 90 = foot
perpendicular (Feldotto et al. 2022, Sec. 2.1: "0 deg (foot extended, so straight at the knee) ...
90 deg"), the project's convention, so it is taken as it is. When the root is itself a position
folder (``<root>/60deg/p1/...``) the position is the root's name. Files that cannot be read, or
whose path does not say the participant and the angle, go to ``Study.failures`` as
``(path, reason)``.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

from synergysim.errors import InputError, check_option
from synergysim.io._common import condition_from_file_name
from synergysim.recording import Study

_PARTICIPANT = re.compile(r"^p(?:articipant)?[\s_-]*(\d+)$", re.IGNORECASE)
_ANGLE = re.compile(r"^(-?\d+(?:\.\d+)?)\s*(?:deg|degs|degrees|°)?$", re.IGNORECASE)


def participant_of(folder_name: str) -> str | None:
    """``"p3"`` for ``p3``, ``P3``, ``participant_3``; None otherwise."""
    match = _PARTICIPANT.match(folder_name.strip())
    return f"p{int(match.group(1))}" if match else None


def angle_of(folder_name: str) -> float | None:
    """60.0 for ``60deg``, ``60``, ``60 deg``; None otherwise."""
    match = _ANGLE.match(folder_name.strip())
    return float(match.group(1)) if match else None


def condition_of(path: Path, root: Path) -> dict:
    """Subject, knee angle and position of a file from its place in the layout.

    Raises InputError (recorded as a failure by :func:`read_study`) when the path does not say
    the participant or the angle, or when the file name's ``_<angle>deg`` disagrees with the folder.
    """
    folders = list(path.relative_to(root).parts[:-1])
    subject = angle = None
    rest = []
    for name in folders:
        if subject is None and participant_of(name):
            subject = participant_of(name)
        elif angle is None and angle_of(name) is not None:
            angle = angle_of(name)
        else:
            rest.append(name)
    named = condition_from_file_name(path)
    if angle is None:
        angle = named.get("knee_angle_deg")
    elif "knee_angle_deg" in named and abs(named["knee_angle_deg"] - angle) > 1e-9:
        raise InputError(path, f"the file name says {named['knee_angle_deg']:g} deg but the folder says {angle:g} deg")
    if subject is None:
        subject = named.get("subject")
    if subject is None:
        raise InputError(path, "the path does not name the participant (a folder p1, p2, ...)")
    if angle is None:
        raise InputError(path, "the path does not give the knee angle (a folder like 60deg or _60deg in the name)")
    position = rest[0] if rest else root.resolve().name
    return {"subject": subject, "knee_angle_deg": angle, "position": position}


def study_files(folder: Path) -> list[Path]:
    """Recording files under ``folder`` (any depth), hidden files and folders left out."""
    from synergysim.io import RECORDING_EXTENSIONS

    files = []
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder)
        if any(part.startswith(".") for part in relative.parts) or not path.is_file():
            continue
        if path.suffix.lower() in RECORDING_EXTENSIONS:
            files.append(path)
    return files


def read_study(folder, *, on_error: str = "record", **options) -> Study:
    """Read every recording of a Leeds-layout study folder.

    Parameters
    ----------
    folder : path-like
        The study root (holding the position folders), or one position folder.
    on_error : {"record", "raise"}, default="record"
        ``record``: a file that fails goes to ``Study.failures`` as ``(path, reason)`` and the
        rest are read; ``raise``: the first failure is raised.
    **options
        Passed to :func:`synergysim.io.read` for every file (``mapping``, ``unit``, ...).

    Returns
    -------
    Study
        Recordings with ``subject``, ``knee_angle_deg`` (from the folders) and ``position`` filled,
        sorted by position, subject, angle.

    Raises
    ------
    InputError
        The folder does not exist, holds no recording files, or none of them could be read.
    """
    from synergysim.io import read

    check_option("on_error", on_error, ("record", "raise"))
    root = Path(folder)
    if not root.exists():
        raise InputError(root, "no such study folder")
    if not root.is_dir():
        raise InputError(root, "is a file, not a study folder (use read for one recording)")
    files = study_files(root)
    if not files:
        raise InputError(root, "the study folder holds no recording files (.csv, .smr, .c3d, .edf, ...)")
    recordings, failures = [], []
    for path in files:
        try:
            condition = condition_of(path, root)
            recordings.append(replace(read(path, **options), **condition))  # re-validates (e.g. the angle)
        except InputError as error:
            if on_error == "raise":
                raise
            failures.append((str(path), error.reason))
    if not recordings:
        first_path, first_reason = failures[0]
        raise InputError(root, f"none of the {len(files)} recording files could be read (first: {first_path}: "
                         f"{first_reason})")
    recordings.sort(key=lambda r: (r.position or "", _subject_number(r.subject), r.knee_angle_deg or 0.0))
    return Study(recordings=recordings, root=root, failures=failures)


def _subject_number(subject):
    match = re.search(r"\d+", subject or "")
    return (int(match.group()) if match else 0, subject or "")
