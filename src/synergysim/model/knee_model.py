"""The knee model as synergysim sees it: an OpenSim model plus the knee conventions.

:class:`KneeModel` wraps an ``opensim.Model`` (built from the parameter table by
:func:`build_knee_model`, or any user ``.osim`` file via :func:`load_model`) and knows which
coordinate is the knee, which sign it has (gait2392's ``knee_angle_r`` is negative in flexion;
synergysim's angle is flexion-positive, degrees) and which of its muscles are the canonical ones.
It pickles as its recipe (Dask workers rebuild their own OpenSim objects).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from synergysim.errors import InputError, check_option
from synergysim.model._opensim import opensim_module
from synergysim.recording import CANONICAL_MUSCLES, canonical_muscle_name

#: Names tried, in order, when a user model's knee coordinate is not given.
KNEE_COORDINATE_CANDIDATES = ("knee_angle_r", "knee_flexion_r", "knee_r", "knee_angle", "knee_flexion")
HIP_COORDINATE_CANDIDATES = ("hip_flexion_r", "hip_flexion")
ANKLE_COORDINATE_CANDIDATES = ("ankle_angle_r", "ankle_angle")
#: The weld of the pelvis to the bed in models built by synergysim (already supine).
BED_JOINT = "bed"


class KneeModel:
    """An OpenSim model with a knee synergysim can drive.

    Attributes
    ----------
    muscles : tuple of str
        Canonical muscles the model has, in ``CANONICAL_MUSCLES`` order.
    muscle_names : dict
        Canonical name -> the model's own muscle name (e.g. ``"RF" -> "rect_fem_r"``).
    knee_coordinate : str
        Name of the knee coordinate in the OpenSim model.
    flexion_sign : {+1, -1}
        +1 if the coordinate grows with flexion, -1 if it falls (gait2392).
    angle_range_deg : (float, float)
        Knee flexion range of the model, degrees (0 = straight, positive = flexed).
    hip_flexion_deg, ankle_deg : float
        The held hip flexion and ankle angle, degrees.
    source : str
        ``"built"`` or the path of the ``.osim`` file.
    """

    def __init__(self, osim_model, *, knee_coordinate: str, flexion_sign: int, hip_flexion_deg: float,
                 ankle_deg: float, recipe: tuple, source: str):
        self._osim = osim_model
        self._state = None
        self.knee_coordinate = knee_coordinate
        self.flexion_sign = int(flexion_sign)
        self.hip_flexion_deg = float(hip_flexion_deg)
        self.ankle_deg = float(ankle_deg)
        self._recipe = recipe
        self.source = source
        self._describe()

    # --- set-up -------------------------------------------------------------------------------
    def _describe(self):
        model = self._osim
        coordinate = model.getCoordinateSet().get(self.knee_coordinate)
        low, high = sorted(
            self.flexion_sign * math.degrees(v) for v in (coordinate.getRangeMin(), coordinate.getRangeMax())
        )
        self.angle_range_deg = (float(low), float(high))
        names: dict[str, str] = {}
        all_muscles = []
        muscle_set = model.getMuscles()
        for i in range(muscle_set.getSize()):
            name = muscle_set.get(i).getName()
            all_muscles.append(name)
            canonical = canonical_muscle_name(name)
            if canonical is not None and canonical not in names:
                names[canonical] = name
        self.muscle_names = {m: names[m] for m in CANONICAL_MUSCLES if m in names}
        self.muscles = tuple(self.muscle_names)
        self.all_muscle_names = tuple(all_muscles)
        self._knee_muscles = None

    @property
    def osim_model(self):
        """The ``opensim.Model`` (rebuilt from the recipe after unpickling)."""
        if self._osim is None:
            fresh = _from_recipe(self._recipe)
            self._osim = fresh._osim
        return self._osim

    @property
    def state(self):
        """The working ``SimTK.State`` of the model (initialised once, reused)."""
        if self._state is None:
            self._state = self.osim_model.initSystem()
        return self._state

    def __getstate__(self):
        data = {k: v for k, v in self.__dict__.items() if not k.endswith("_cache")}
        data["_osim"] = None
        data["_state"] = None
        return data

    def __setstate__(self, data):
        self.__dict__.update(data)

    def __repr__(self):
        return (f"KneeModel(source={self.source!r}, muscles={self.muscles}, knee={self.knee_coordinate!r}, "
                f"hip_flexion_deg={self.hip_flexion_deg:g}, ankle_deg={self.ankle_deg:g})")

    # --- conventions ----------------------------------------------------------------------------
    def coordinate_value(self, angle_deg: float) -> float:
        """The knee coordinate value (radians, the model's sign) for a flexion angle in degrees."""
        return self.flexion_sign * math.radians(float(angle_deg))

    def knee(self):
        """The knee ``opensim.Coordinate``."""
        return self.osim_model.getCoordinateSet().get(self.knee_coordinate)

    def set_knee_angle(self, state, angle_deg: float) -> None:
        """Put the knee at ``angle_deg`` (flexion, degrees) with zero speeds in ``state``."""
        coordinate = self.knee()
        coordinate.setValue(state, self.coordinate_value(angle_deg))
        state.updU().setToZero()

    def check_angle(self, angle_deg, *, source: str = "angle_deg") -> float:
        """The angle as a float, or :class:`InputError` if outside :attr:`angle_range_deg`."""
        try:
            angle = float(angle_deg)
        except (TypeError, ValueError):
            raise InputError(source, f"knee angle must be a number of degrees, got {angle_deg!r}") from None
        low, high = self.angle_range_deg
        if not (math.isfinite(angle) and low - 1e-9 <= angle <= high + 1e-9):
            raise InputError(
                source, f"knee flexion angle {angle:g} deg is outside the model's range {low:g} to {high:g} deg"
            )
        return angle

    def check_activations(self, activations: Mapping[str, float], *, source: str = "activations") -> dict:
        """Canonical name -> activation for the model's muscles (missing ones 0).

        Raises :class:`InputError` for unknown muscle names, non-numbers and values outside [0, 1].
        Canonical muscles the model lacks (a user model without, e.g., MG) are ignored.
        """
        if activations is None:
            activations = {}
        if not isinstance(activations, Mapping):
            raise InputError(source, "activations must be a mapping muscle -> value in [0, 1]")
        values = {m: 0.0 for m in self.muscles}
        for label, value in activations.items():
            muscle = canonical_muscle_name(str(label))
            if muscle is None:
                raise InputError(source, f"unknown muscle {label!r} (known: {', '.join(CANONICAL_MUSCLES)})")
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise InputError(source, f"activation of {muscle} is not a number: {value!r}") from None
            if not (math.isfinite(number) and 0.0 <= number <= 1.0):
                raise InputError(source, f"activation of {muscle} is {number:g}, outside [0, 1]")
            if muscle in values:
                values[muscle] = number
        return values

    def knee_muscles(self) -> tuple[str, ...]:
        """The model's own names of the muscles that cross the knee (moment arm > 0.1 mm somewhere)."""
        if self._knee_muscles is None:
            model = self.osim_model
            state = opensim_module().State(self.state)
            coordinate = self.knee()
            low, high = self.angle_range_deg
            crossing = []
            muscles = model.getMuscles()
            probes = np.linspace(max(low, 0.0), min(high, 110.0), 5)
            for i in range(muscles.getSize()):
                muscle = muscles.get(i)
                for angle in probes:
                    self.set_knee_angle(state, angle)
                    if abs(muscle.computeMomentArm(state, coordinate)) > 1e-4:
                        crossing.append(muscle.getName())
                        break
            self._knee_muscles = tuple(crossing)
        return self._knee_muscles

    def export(self, path) -> Path:
        """Write the model as an ``.osim`` file OpenSim (and its GUI) loads; returns the path."""
        path = Path(path)
        if path.suffix.lower() != ".osim":
            raise InputError(path, "the model file must end in .osim")
        if not path.parent.exists():
            raise InputError(path, f"folder {path.parent} does not exist")
        self.osim_model.printToXML(str(path))
        return path


def _from_recipe(recipe):
    kind, args, kwargs = recipe
    if kind == "build":
        return build_knee_model(**kwargs)
    return load_model(*args, **kwargs)


def _check_angle_option(name, value, low, high):
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(name, f"expected a number of degrees, got {value!r}") from None
    if not (math.isfinite(number) and low <= number <= high):
        raise InputError(name, f"{number:g} deg is outside {low:g} to {high:g} deg")
    return number


def build_knee_model(*, hip_flexion_deg: float = 0.0, ankle_deg: float = 0.0, mass_kg: float | None = None,
                     thigh_length_m: float | None = None, shank_length_m: float | None = None,
                     knee_joint: str = "gait2392", parameters: str | Path | None = None) -> KneeModel:
    """The paper's supine knee-extension model, built through the OpenSim API.

    Parameters
    ----------
    hip_flexion_deg : float, default=0
        Held hip flexion, degrees (0 = supine, thigh flat on the bed).
    ankle_deg : float, default=0
        Held ankle angle, degrees (0 = neutral, positive = dorsiflexion as in gait2392).
    mass_kg, thigh_length_m, shank_length_m : float, optional
        Scale to a subject (body mass; hip-knee and knee-ankle joint-centre distances at full
        extension, m). Defaults: gait2392's 75.16 kg, 0.396 m, 0.43 m. Mass scales every
        segment's mass and inertia; the lengths scale femur and tibia uniformly with their joint
        frames, knee translations, mass centres, inertias and muscle path points, and each
        muscle's optimal fibre and tendon slack lengths with its path; maximal isometric forces
        are not scaled (as in OpenSim's Scale Tool).
    knee_joint : {"gait2392", "pin"}, default="gait2392"
        gait2392's knee (tibia translations follow the angle) or a plain pin.
    parameters : path, optional
        A parameter table (TOML) in place of the packaged gait2392 table.

    Returns
    -------
    KneeModel
        Knee coordinate ``knee_angle_r`` (gait2392's sign, negative in flexion; handled by the
        model), muscles RF VL VM ST BF MG TA.
    """
    from synergysim.model.build import KNEE_JOINTS, build_osim_model
    from synergysim.model.parameters import load_parameters

    check_option("knee_joint", knee_joint, KNEE_JOINTS)
    hip = _check_angle_option("hip_flexion_deg", hip_flexion_deg, -30.0, 120.0)
    ankle = _check_angle_option("ankle_deg", ankle_deg, -50.0, 40.0)
    for name, value, low, high in (("mass_kg", mass_kg, 20.0, 250.0), ("thigh_length_m", thigh_length_m, 0.2, 0.7),
                                   ("shank_length_m", shank_length_m, 0.2, 0.7)):
        if value is not None and not (isinstance(value, (int, float)) and low <= float(value) <= high):
            raise InputError(name, f"expected a number between {low:g} and {high:g}, got {value!r}")
    table = load_parameters(parameters)
    osim_model = build_osim_model(
        table, hip_flexion_deg=hip, ankle_deg=ankle, knee_joint=knee_joint, mass_kg=mass_kg,
        thigh_length_m=thigh_length_m, shank_length_m=shank_length_m,
    )
    kwargs = dict(hip_flexion_deg=hip, ankle_deg=ankle, mass_kg=mass_kg, thigh_length_m=thigh_length_m,
                  shank_length_m=shank_length_m, knee_joint=knee_joint,
                  parameters=None if parameters is None else str(parameters))
    return KneeModel(osim_model, knee_coordinate=table["joints"]["knee_r"]["coordinate"], flexion_sign=-1,
                     hip_flexion_deg=hip, ankle_deg=ankle, recipe=("build", (), kwargs), source="built")


def detect_flexion_sign(range_min_rad: float, range_max_rad: float) -> int:
    """+1 if a knee coordinate's range says flexion is positive, -1 if negative (gait2392).

    Knee flexion reaches 120-160 degrees, hyperextension a few degrees, so the end of the range
    farther from zero is the flexion side.
    """
    return -1 if abs(range_min_rad) > abs(range_max_rad) else 1


def load_model(path, *, knee_coordinate: str | None = None, flexion_sign: int | None = None,
               hip_flexion_deg: float = 0.0, ankle_deg: float = 0.0) -> KneeModel:
    """A user ``.osim`` model as a :class:`KneeModel`, posed supine.

    Muscles are matched to the canonical names through the alias table (gait2392 ``rect_fem_r``,
    Rajagopal ``recfem_r``, ...); unmatched muscles stay at zero activation (passive only). The
    hip flexion and ankle coordinates (``hip_flexion_r``, ``ankle_angle_r``) are held at the given
    angles (degrees), every other coordinate at 0 and locked; gravity is turned to point posterior
    (-x of the model's ground, OpenSim's convention x = anterior), which is lying supine; a model
    exported by synergysim (pelvis welded to a ``bed`` joint) already lies supine and keeps its
    gravity.

    Parameters
    ----------
    path : path
        The ``.osim`` file.
    knee_coordinate : str, optional
        Name of the knee coordinate; found among ``knee_angle_r``, ... when not given.
    flexion_sign : {+1, -1}, optional
        Whether the coordinate grows (+1) or falls (-1) with flexion; detected from its range.
    """
    osim = opensim_module()
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "model file not found")
    try:
        model = osim.Model(str(path))
        model.initSystem()
    except Exception as error:  # OpenSim raises RuntimeError with its own message
        message = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise InputError(path, f"OpenSim could not load the model ({message})") from None
    coordinates = model.getCoordinateSet()
    names = [coordinates.get(i).getName() for i in range(coordinates.getSize())]
    if knee_coordinate is None:
        knee_coordinate = next((c for c in KNEE_COORDINATE_CANDIDATES if c in names), None)
        if knee_coordinate is None:
            raise InputError(path, f"no knee coordinate found (tried {', '.join(KNEE_COORDINATE_CANDIDATES)}); "
                                   "name it with knee_coordinate / --knee-coordinate")
    elif knee_coordinate not in names:
        raise InputError(path, f"the model has no coordinate {knee_coordinate!r}")
    knee = coordinates.get(knee_coordinate)
    if flexion_sign is None:
        flexion_sign = detect_flexion_sign(knee.getRangeMin(), knee.getRangeMax())
    elif flexion_sign not in (1, -1):
        raise InputError("flexion_sign", f"must be +1 or -1, got {flexion_sign!r}")
    hip = _check_angle_option("hip_flexion_deg", hip_flexion_deg, -30.0, 120.0)
    ankle = _check_angle_option("ankle_deg", ankle_deg, -50.0, 40.0)

    dependent = set()
    constraints = model.getConstraintSet()
    for i in range(constraints.getSize()):
        coupler = osim.CoordinateCouplerConstraint.safeDownCast(constraints.get(i))
        if coupler is not None:
            dependent.add(coupler.getDependentCoordinateName())
    held = {}
    hip_name = next((c for c in HIP_COORDINATE_CANDIDATES if c in names), None)
    ankle_name = next((c for c in ANKLE_COORDINATE_CANDIDATES if c in names), None)
    if hip_name:
        held[hip_name] = hip
    if ankle_name:
        held[ankle_name] = ankle
    for name in names:
        coordinate = coordinates.get(name)
        if name == knee_coordinate or name in dependent:
            continue
        value = math.radians(held[name]) if name in held else 0.0
        if coordinate.getMotionType() == osim.Coordinate.Translational and name not in held:
            value = coordinate.getDefaultValue()  # keep e.g. pelvis height
        coordinate.setDefaultValue(value)
        coordinate.setDefaultLocked(True)
    knee.setDefaultValue(0.0)
    knee.setDefaultLocked(False)
    if not model.getJointSet().contains(BED_JOINT):
        # a standing model: lie it supine by turning gravity posterior (a model synergysim
        # exported already lies on its bed)
        g = model.getGravity()
        magnitude = math.sqrt(g.get(0) ** 2 + g.get(1) ** 2 + g.get(2) ** 2)
        model.setGravity(osim.Vec3(-magnitude, 0.0, 0.0))
    kwargs = dict(knee_coordinate=knee_coordinate, flexion_sign=flexion_sign, hip_flexion_deg=hip, ankle_deg=ankle)
    return KneeModel(model, knee_coordinate=knee_coordinate, flexion_sign=flexion_sign, hip_flexion_deg=hip,
                     ankle_deg=ankle, recipe=("load", (str(path),), kwargs), source=str(path))
