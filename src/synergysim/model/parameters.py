"""The parameter table of the knee model (``model/data/gait2392_knee.toml``).

The table holds segment masses and inertias, joint frames and the seven muscles' Thelen2003
parameters and paths, all read off the published gait2392 model (Delp et al. 1990; Anderson &
Pandy 1999, 2001; Thelen 2003; sources listed in the file's header). It is the one place to change
a parameter: :func:`synergysim.model.build_knee_model` builds the OpenSim model from it.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from synergysim.errors import InputError
from synergysim.recording import CANONICAL_MUSCLES

#: The packaged table.
DEFAULT_TABLE = "gait2392_knee.toml"

#: Bodies of the model, proximal to distal (the pelvis is welded to the bed).
BODY_NAMES: tuple[str, ...] = ("pelvis", "femur_r", "tibia_r", "talus_r", "calcn_r", "toes_r")

_MUSCLE_KEYS = (
    "opensim_name", "max_isometric_force_n", "optimal_fiber_length_m", "tendon_slack_length_m",
    "pennation_angle_rad", "path",
)


def load_parameters(path: str | Path | None = None) -> dict:
    """Read and check a parameter table (TOML); the packaged gait2392 table by default.

    Returns
    -------
    dict
        ``{"model": {...}, "bodies": {name: {...}}, "joints": {name: {...}},
        "muscles": {canonical name: {...}}}`` with units as the key suffixes say.
    """
    try:
        if path is None:
            text = resources.files("synergysim.model").joinpath("data").joinpath(DEFAULT_TABLE).read_bytes()
            source = DEFAULT_TABLE
        else:
            source = str(path)
            text = Path(path).read_bytes()
        table = tomllib.loads(text.decode("utf-8"))
    except FileNotFoundError:
        raise InputError(path, "parameter table not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError(source, f"not a readable TOML parameter table ({error})") from None
    for section in ("model", "bodies", "joints", "muscles"):
        if section not in table:
            raise InputError(source, f"the parameter table has no [{section}] section")
    for body in BODY_NAMES:
        if body not in table["bodies"]:
            raise InputError(source, f"the parameter table has no body {body!r}")
    for joint in ("hip_r", "knee_r", "ankle_r", "subtalar_r", "mtp_r"):
        if joint not in table["joints"]:
            raise InputError(source, f"the parameter table has no joint {joint!r}")
    for muscle, values in table["muscles"].items():
        if muscle not in CANONICAL_MUSCLES:
            raise InputError(source, f"muscle {muscle!r} is not one of {', '.join(CANONICAL_MUSCLES)}")
        missing = [key for key in _MUSCLE_KEYS if key not in values]
        if missing:
            raise InputError(source, f"muscle {muscle} lacks {', '.join(missing)}")
        for key in ("max_isometric_force_n", "optimal_fiber_length_m", "tendon_slack_length_m"):
            if not values[key] > 0:
                raise InputError(source, f"muscle {muscle}: {key} must be positive, got {values[key]}")
    return table
