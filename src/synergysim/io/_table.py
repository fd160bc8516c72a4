"""Parse a delimited text table of numbers, saying exactly where it is broken.

Used by the Leeds CSV and generic CSV/TSV readers. Parsing is pandas' C tokenizer. A clean table
costs one parse and two vectorised byte counts (:func:`_clean_table`); only when those say
something is wrong are the checks run that locate the offending line and column for the message
(:func:`_checked_table`).
"""

from __future__ import annotations

import csv
import io
import re
import warnings
from pathlib import Path

import numpy as np

from synergysim.errors import InputError


def first_line(path: Path, *, limit: int = 65536) -> str:
    with open(path, "rb") as handle:
        return _first_line_of(handle.read(limit), limit=limit)


def _last_line(path: Path) -> tuple[int, str]:
    """(number of lines, last non-empty line) read from the file's tail."""
    size = path.stat().st_size
    with open(path, "rb") as handle:
        handle.seek(max(0, size - 65536))
        tail = handle.read().decode("utf-8", errors="replace")
    with open(path, "rb") as handle:
        n_lines = sum(chunk.count(b"\n") for chunk in iter(lambda: handle.read(1 << 20), b""))
    lines = tail.rstrip("\r\n").split("\n")
    if not tail.endswith("\n"):
        n_lines += 1
    return n_lines, lines[-1].rstrip("\r") if lines else ""


def sniff_delimiter(line: str) -> str:
    """Tab, comma or semicolon, whichever splits the header line into most fields."""
    counts = {d: line.count(d) for d in ("\t", ",", ";")}
    best = max(counts, key=counts.get)
    return best if counts[best] > 0 else ","


def split_header(line: str, delimiter: str) -> list[str]:
    return [field.strip() for field in next(csv.reader([line], delimiter=delimiter, skipinitialspace=True))]


def ragged_line(path: Path, *, delimiter: str, n_fields: int, first_line: int) -> tuple[int, int] | None:
    """``(line number, fields)`` of the first line from ``first_line`` (1-based) on whose number of
    ``delimiter``-separated fields is not ``n_fields``, or None. Blank lines are skipped; data
    fields are numbers, so no field holds a quoted delimiter."""
    buffer = np.frombuffer(path.read_bytes(), dtype=np.uint8)
    newlines = np.flatnonzero(buffer == 10)
    starts = np.concatenate([[0], newlines + 1])
    ends = np.concatenate([newlines, [len(buffer)]])
    lengths = ends - starts
    carriage = (lengths > 0) & (buffer[np.maximum(ends - 1, 0)] == 13) if len(buffer) else np.zeros(0, bool)
    lengths = lengths - carriage
    delimiters = np.flatnonzero(buffer == ord(delimiter))
    counts = np.bincount(np.searchsorted(newlines, delimiters), minlength=len(starts))[: len(starts)] + 1
    wrong = (counts != n_fields) & (lengths > 0)
    wrong[: max(0, first_line - 1)] = False
    found = np.flatnonzero(wrong)
    if len(found) == 0:
        return None
    return int(found[0]) + 1, int(counts[found[0]])


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _options(delimiter: str, header: bool) -> dict:
    """The one set of ``pandas.read_csv`` options both paths parse with (so they agree on values)."""
    return dict(sep=delimiter, header=0 if header else None, skipinitialspace=True, index_col=False,
                skip_blank_lines=True, engine="c", encoding="utf-8-sig")


def read_numeric_table(path: Path, *, delimiter: str, header: bool) -> tuple[list[str], np.ndarray, int]:
    """Labels, values (rows x columns, float) and the file line number of the first data row.

    Raises :class:`InputError` naming the line and column for a truncated last line, a row with the
    wrong number of fields, a non-numeric cell, or an empty/NaN cell.

    A table that parses cleanly is returned from one pandas parse (:func:`_clean_table`); any
    other goes through the checks that say where it is broken (:func:`_checked_table`), which
    give the same values for a table they accept.
    """
    raw = path.read_bytes()
    clean = _clean_table(raw, delimiter=delimiter, header=header, path=path)
    if clean is not None:
        return clean
    return _checked_table(path, delimiter=delimiter, header=header)


def _clean_table(raw: bytes, *, delimiter: str, header: bool, path: Path | None = None
                 ) -> tuple[list[str], np.ndarray, int] | None:
    """The table parsed by pandas when nothing is wrong with it, else None (nothing raised).

    "Nothing wrong" is what :func:`_checked_table` would accept: pandas parses every cell as a
    finite number into ``n`` columns (``n`` from the first line), and every line after the header
    is one data row with exactly ``n - 1`` delimiters. The line check is by counting: pandas pads a
    short row with NaN (rejected) and can only merge, never split, delimiter-separated fields, so
    each row has at least ``n - 1`` delimiters; if the file holds exactly ``rows + header`` lines
    (no blank, whitespace-only or quoted multi-line ones; trailing newlines aside) and exactly
    ``(n - 1) * rows`` delimiters after the header, each row has exactly ``n - 1``, so no line is
    ragged (:func:`ragged_line` would find none). A lone carriage return (which pandas, not
    :func:`ragged_line`, takes for a line break) sends the file to the checks.

    pandas parses ``path`` (the file ``raw`` was read from: its C reader is faster than a buffer's)
    when given, else ``raw``; without ``skipinitialspace`` when the file holds no space or tab at
    all (the option then changes nothing and costs a fifth of the parse).
    """
    import pandas as pd

    head = _first_line_of(raw)
    if not head.strip():
        return None
    labels = split_header(head, delimiter) if header else [str(i) for i in range(len(split_header(head, delimiter)))]
    n_columns = len(labels)
    try:
        with warnings.catch_warnings():  # a first row longer than the header: the checks say so
            warnings.simplefilter("ignore", pd.errors.ParserWarning)
            options = _options(delimiter, header)
            if delimiter in ",;" and b" " not in raw and b"\t" not in raw:
                options["skipinitialspace"] = False
            frame = pd.read_csv(io.BytesIO(raw) if path is None else path, **options)
    except Exception:  # the checks say what is wrong
        return None
    if not len(frame) or frame.shape[1] != n_columns or not all(dtype.kind in "fiu" for dtype in frame.dtypes):
        return None
    values = frame.to_numpy(dtype=float)
    if not np.isfinite(values).all():
        return None
    buffer = np.frombuffer(raw, dtype=np.uint8)
    if b"\r" in raw and np.count_nonzero(buffer == 13) != raw.count(b"\r\n"):
        return None
    end = len(raw)
    while end and raw[end - 1] in b"\r\n":  # trailing newlines (pandas skips the blank lines they make)
        end -= 1
    n_lines = int(np.count_nonzero(buffer[:end] == 10)) + 1
    n_delimiters = int(np.count_nonzero(buffer[:end] == ord(delimiter)))
    if header:  # the header's own delimiters (a quoted name may hold one)
        header_end = raw.find(b"\n")
        n_delimiters -= raw[: header_end if header_end >= 0 else end].count(delimiter.encode())
    if n_lines != len(frame) + int(header) or n_delimiters != (n_columns - 1) * len(frame):
        return None
    return labels, values, 2 if header else 1


def _first_line_of(raw: bytes, *, limit: int = 65536) -> str:
    """:func:`first_line` of a file's bytes."""
    text = raw[:limit].decode("utf-8-sig", errors="replace")
    return text.splitlines()[0] if text.strip() else ""


def _checked_table(path: Path, *, delimiter: str, header: bool) -> tuple[list[str], np.ndarray, int]:
    """:func:`read_numeric_table` with every check run first: the path for a table with a problem."""
    import pandas as pd

    head = first_line(path)
    if not head.strip():
        raise InputError(path, "the file is empty")
    labels = split_header(head, delimiter) if header else [str(i) for i in range(len(split_header(head, delimiter)))]
    n_columns = len(labels)
    first_data_line = 2 if header else 1
    n_lines, last = _last_line(path)
    if n_lines < first_data_line or (header and n_lines == 1 and last.strip() == head.strip()):
        raise InputError(path, "the file has a header but no data rows")
    n_last = len(last.split(delimiter))
    if last.strip() and n_last < n_columns:
        raise InputError(path, f"the file is truncated: its last line (line {n_lines}) has {n_last} of "
                         f"{n_columns} fields")
    ragged = ragged_line(path, delimiter=delimiter, n_fields=n_columns, first_line=first_data_line)
    if ragged is not None:
        raise InputError(path, f"line {ragged[0]} has {ragged[1]} fields, but the {'header' if header else 'first line'} "
                         f"has {n_columns}")
    options = _options(delimiter, header)
    try:
        frame = pd.read_csv(path, **options)
        numeric = all(dtype.kind in "fiu" for dtype in frame.dtypes)
        if len(frame) and frame.shape[1] == n_columns and numeric:
            values = frame.to_numpy(dtype=float)
            if np.isfinite(values).all():
                return labels, values, first_data_line
        # something is wrong: read again as text to say where
        frame = pd.read_csv(path, dtype=str, keep_default_na=False, na_filter=False, **options)
    except pd.errors.ParserError as error:
        message = str(error).strip()
        match = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", message)
        if match:
            raise InputError(path, f"line {match.group(2)} has {match.group(3)} fields, expected "
                             f"{match.group(1)}") from None
        raise InputError(path, f"not a readable table: {message}") from None
    except UnicodeDecodeError:
        raise InputError(path, "not a text table (cannot be decoded as UTF-8)") from None
    except pd.errors.EmptyDataError:
        raise InputError(path, "the file has no data rows") from None
    if len(frame) == 0:
        raise InputError(path, "the file has a header but no data rows")
    if frame.shape[1] != n_columns:
        raise InputError(path, f"the header has {n_columns} columns but the rows have {frame.shape[1]}")
    for j in range(n_columns):
        for row, cell in enumerate(frame.iloc[:, j].to_numpy()):
            text = str(cell).strip()
            if text == "":
                problem = "an empty cell"
            elif not _is_number(text):
                problem = f"a non-numeric value {text!r}"
            elif not np.isfinite(float(text)):
                problem = f"the value {text}"
            else:
                continue
            raise InputError(path, f"column {labels[j]!r} has {problem} at line {row + first_data_line}")
    raise InputError(path, "the table could not be read as numbers")  # not reached: a cell is bad
