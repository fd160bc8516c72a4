"""Read a study folder in the Leeds layout into a :class:`~synergysim.recording.Study`.

Two layouts (Feldotto et al. 2022 data; the lab's folder convention)::

    <root>/<Position>/<Internal Knee Angle>/<Participant>/<file>.csv    e.g. Supine/60deg/p1/p1_60deg.csv
    <root>/<Position>/<Participant>/<Internal Knee Angle>/<file>.csv    e.g. Supine/p1/60deg/p1_60deg.csv

Participants are ``p1``, ``p2``, ...; angle folders ``60deg``, ``60``, ``60 deg``; file names carry
``_<angle>deg``. The "internal knee angle" of the folders is knee flexion, 0 = straight leg, 90 = foot
perpendicular (Feldotto et al. 2022, Sec. 2.1: "0 deg (foot extended, so straight at the knee) ...
90 deg"), the project's convention, so it is taken as it is. When the root is itself a position
folder (``<root>/60deg/p1/...``) the position is the root's name. Files that cannot be read, or
whose path does not say the angle, go to ``Study.failures`` as ``(path, reason)``; so do the
entries of the folder that cannot be read as files (:func:`study_entries`): symbolic links leaving the
study, dangling links, FIFOs and devices, folders that cannot be listed. A link whose target is in
the study is followed.

A file whose path names no participant takes the subject its file name or header gives (``p3_...``,
the UCI ``3A...``); failing that it is its own subject (its path in the study, without the
extension), with a warning in ``metadata['warnings']``: it is never normalised together with other
subjects' recordings by accident. ``subjects=`` groups recordings instead. A workbook with several
sheets gives one recording per sheet.
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import replace
from pathlib import Path

from synergysim.errors import InputError, check_option
from synergysim.io._common import condition_from_file_name
from synergysim.recording import Study

_PARTICIPANT = re.compile(r"^p(?:articipant)?[\s_-]*(\d+)$", re.IGNORECASE)
_ANGLE = re.compile(r"^(-?\d+(?:\.\d+)?)\s*(?:deg|degs|degrees|°)?$", re.IGNORECASE)


def participant_of(folder_name: str) -> str | None:
    """``"p3"`` for ``p3``, ``P3``, ``participant_3``; None otherwise.

    >>> participant_of("P3"), participant_of("participant_12"), participant_of("60deg")
    ('p3', 'p12', None)
    """
    match = _PARTICIPANT.match(folder_name.strip())
    return f"p{int(match.group(1))}" if match else None


def angle_of(folder_name: str) -> float | None:
    """60.0 for ``60deg``, ``60``, ``60 deg``; None otherwise.

    >>> angle_of("60deg"), angle_of("60 deg"), angle_of("-30deg"), angle_of("p1")
    (60.0, 60.0, -30.0, None)
    """
    match = _ANGLE.match(folder_name.strip())
    return float(match.group(1)) if match else None


def condition_of(path: Path, root: Path) -> dict:
    """Subject, knee angle and position of a file from its place in the layout.

    Raises InputError when the path does not say the participant or the angle, or when the file
    name's ``_<angle>deg`` disagrees with the folder (:func:`path_condition` says what the path
    gives without requiring the participant).
    """
    condition = path_condition(path, root)
    if condition["subject"] is None:
        raise InputError(path, "the path does not name the participant (a folder p1, p2, ...)")
    if condition["knee_angle_deg"] is None:
        raise InputError(path, "the path does not give the knee angle (a folder like 60deg or _60deg in the name)")
    return condition


def path_condition(path: Path, root: Path) -> dict:
    """What a file's place in the layout says: subject and knee angle (None where it says nothing)
    and position. InputError when the file name's ``_<angle>deg`` disagrees with the folder."""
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
    position = rest[0] if rest else root.resolve().name
    return {"subject": subject, "knee_angle_deg": angle, "position": position}


def study_files(folder: Path) -> list[Path]:
    """Recording files under ``folder`` (any depth), in sorted order; see :func:`study_entries`."""
    return study_entries(folder)[0]


def study_entries(folder: Path) -> tuple[list[Path], list[tuple[str, str]]]:
    """Recording files under ``folder`` (any depth), and the entries that cannot be read as one.

    Hidden files and folders (``.name``) and regular files of other extensions are left out. A
    symbolic link whose target is inside the study is followed, unless its target is read at its
    own place already (it is then a failure "not read twice": each file is read once); every
    other odd entry is a ``(path, reason)`` failure: a link leaving the study, a dangling link, a
    link loop, a FIFO, socket or device, a folder that cannot be listed. The files are in sorted
    order of their path in the study.
    """
    from synergysim.io import RECORDING_EXTENSIONS

    root = folder.resolve()
    files, odd, links = [], [], []
    seen_folders, seen_files = {root}, set()

    def visit(directory: Path) -> None:
        try:
            entries = sorted(os.scandir(directory), key=lambda e: e.name)
        except OSError as error:
            odd.append((str(directory), f"the folder cannot be listed ({error.strerror or error}); its recordings "
                        "are not read"))
            return
        for entry in entries:
            if entry.name.startswith("."):
                continue
            path = directory / entry.name
            try:
                if entry.is_symlink():
                    links.append(path)  # after the study's own files and folders, so those are read at their place
                    continue
                mode = entry.stat(follow_symlinks=False).st_mode
            except OSError as error:
                odd.append((str(path), f"cannot be looked at ({error.strerror or error}): not read"))
                continue
            take(path, mode, path.resolve())

    def take(path: Path, mode: int, real: Path, link: bool = False) -> None:
        if stat.S_ISDIR(mode):
            if real in seen_folders:
                odd.append((str(path), f"a symbolic link to a folder of the study read at its own place ({real}): "
                            "not read twice"))
                return
            seen_folders.add(real)
            visit(path)
        elif stat.S_ISREG(mode):
            if path.suffix.lower() not in RECORDING_EXTENSIONS:
                return
            if real in seen_files:
                odd.append((str(path), f"a symbolic link to a file of the study read at its own place ({real}): "
                            "not read twice"))
                return
            seen_files.add(real)
            files.append(path)
        else:
            what = _special_kind(mode) if not link else f"a symbolic link to {_special_kind(mode)} ({real})"
            odd.append((str(path), f"{what}, not a file: not read"))

    visit(folder)
    while links:
        path = links.pop(0)
        try:
            target_text = os.readlink(path)
            try:
                real = path.resolve(strict=True)
            except FileNotFoundError:
                odd.append((str(path), f"a dangling symbolic link (to {target_text}, which does not exist): not read"))
                continue
            except RuntimeError:  # a loop of links
                odd.append((str(path), f"a symbolic link in a loop (to {target_text}): not read"))
                continue
            if real != root and root not in real.parents:
                odd.append((str(path), f"a symbolic link leaving the study (to {real}): not followed; copy the "
                            "recordings into the study folder"))
                continue
            mode = real.stat().st_mode
        except OSError as error:
            odd.append((str(path), f"cannot be looked at ({error.strerror or error}): not read"))
            continue
        take(path, mode, real, link=True)
    files.sort(key=lambda p: p.relative_to(folder).parts)
    odd.sort()
    return files, odd


def _special_kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    return "not a regular file"


def place_recording(recording, path: Path, root: Path, *, subjects=None):
    """The recording with its condition from its place in the study (:func:`path_condition`).

    The subject: ``subjects`` (the user's grouping, see :func:`read_study`), else the path's
    participant folder, else what the file itself says, else the recording is its own subject
    (its path in the study without the extension, and the sheet), with a warning. The knee angle:
    the path's, else the file's (a workbook's sheet name); InputError when neither gives it.
    """
    from synergysim.io import own_subject
    from synergysim.io._common import add_warning

    path, root = Path(path), Path(root)
    condition = path_condition(path, root)
    relative = path.relative_to(root)
    sheet = recording.metadata.get("sheet")
    metadata = dict(recording.metadata)
    given = _given_subject(subjects, relative, sheet)
    own = own_subject(recording.source, sheet)
    if given is not None:
        condition["subject"] = given
        metadata["warnings"] = [w for w in metadata.get("warnings", []) if "its own subject" not in w]
    elif condition["subject"] is None:
        if recording.subject is not None and recording.subject != own:
            condition["subject"] = recording.subject  # the file name or header named it
        else:
            condition["subject"] = own_subject(relative, sheet)
            metadata["warnings"] = [w for w in metadata.get("warnings", []) if "its own subject" not in w]
            add_warning(metadata, f"the path names no participant (a folder p1, p2, ...) and the file no subject: "
                                  f"it is its own subject {condition['subject']!r} (normalised on its own; group "
                                  "recordings with subjects=)")
    else:
        metadata["warnings"] = [w for w in metadata.get("warnings", []) if "its own subject" not in w]
    if condition["knee_angle_deg"] is None:
        condition["knee_angle_deg"] = recording.knee_angle_deg
    if condition["knee_angle_deg"] is None:
        raise InputError(path, "the path does not give the knee angle (a folder like 60deg or _60deg in the name)")
    if not metadata.get("warnings"):
        metadata.pop("warnings", None)
    return replace(recording, metadata=metadata, **condition)  # re-validates (e.g. the angle)


def _given_subject(subjects, relative: Path, sheet):
    """The subject ``subjects`` gives a file (its path in the study, with ``[sheet]`` for a sheet)."""
    if subjects is None:
        return None
    if isinstance(subjects, str):
        return subjects
    if not isinstance(subjects, dict):
        raise InputError("subjects", f"expected a subject name or a dict of file -> subject, got {type(subjects).__name__}")
    keys = [relative.as_posix(), relative.with_suffix("").as_posix(), relative.name, relative.stem]
    if sheet is not None:
        keys = [f"{k}[{sheet}]" for k in keys] + keys
    for key in keys:
        if key in subjects:
            return str(subjects[key])
    return None


def read_study(folder, *, on_error: str = "record", subjects=None, **options) -> Study:
    """Read every recording of a Leeds-layout study folder.

    Parameters
    ----------
    folder : path-like
        The study root (holding the position folders), or one position folder.
    on_error : {"record", "raise"}, default="record"
        ``record``: a file that fails goes to ``Study.failures`` as ``(path, reason)`` and the
        rest are read; ``raise``: the first failure is raised.
    subjects : str or dict, optional
        The user's grouping of recordings into subjects: one name for every recording, or
        ``{file: subject}`` with the file's path in the study (``"Seated/90deg/rec3.csv"``, with or
        without the extension, or just its name, with or without the extension;
        ``"...xlsx[Sheet 2]"`` for one sheet). Files it
        does not name keep the subject their path or file gives.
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
    from synergysim.io import read_recordings

    check_option("on_error", on_error, ("record", "raise"))
    if "subject" in options:
        raise InputError("subject", "read_study groups recordings with subjects= (a name, or file -> subject)")
    root = Path(folder)
    if not root.exists():
        raise InputError(root, "no such study folder")
    if not root.is_dir():
        raise InputError(root, "is a file, not a study folder (use read for one recording)")
    files, failures = study_entries(root)
    if not files:
        found = f" ({len(failures)} entries that are not: first {failures[0][0]}: {failures[0][1]})" if failures else ""
        raise InputError(root, "the study folder holds no recording files (.csv, .smr, .c3d, .edf, .xlsx, ...)"
                         + found)
    if failures and on_error == "raise":
        raise InputError(*failures[0])
    recordings = []
    for path in files:
        try:
            for recording in read_recordings(path, **options):
                recordings.append(place_recording(recording, path, root, subjects=subjects))
        except InputError as error:
            if on_error == "raise":
                raise
            failures.append((str(path), error.reason))
    if not recordings:
        first_path, first_reason = failures[0]
        raise InputError(root, f"none of the {len(files)} recording files could be read (first: {first_path}: "
                         f"{first_reason})")
    recordings.sort(key=lambda r: (r.position or "", _subject_number(r.subject), r.knee_angle_deg or 0.0,
                                   str(r.source), str(r.metadata.get("sheet", ""))))
    return Study(recordings=recordings, root=root, failures=failures)


def _subject_number(subject):
    match = re.search(r"\d+", subject or "")
    return (int(match.group()) if match else 0, subject or "")
