"""What a study measures: the joint, its angle convention, the task's torque direction and the
EMG channels. Every layer reads this one description (a :class:`Task`); nothing here imports
OpenSim or a subpackage.

Conventions (clinical ones where they are standard; :data:`JOINTS`):

======  =================================  ======================  ==========================
joint   angle, degrees, positive =          default task            default channels
======  =================================  ======================  ==========================
knee    flexion (0 = straight leg)          extension               RF VL VM ST BF MG TA
elbow   flexion (0 = straight arm)          flexion                 BB BRA BR TB
ankle   dorsiflexion (0 = neutral)          plantarflexion          MG LG SOL TA
hip     flexion (0 = neutral)               extension               GMAX ST BF RF
other   the model coordinate's own sign     ``coordinate``          (must be given)
======  =================================  ======================  ==========================

A torque is reported positive in the task's direction (``positive``): the knee's extension
torque is positive, as it always was in synergysim; a flexion task on the knee reports flexion
torque positive. A task on a coordinate of no named joint reports the torque along the
coordinate (``positive = "coordinate"``).

>>> task = knee_task()
>>> task.joint, task.positive, task.channels[:3], task.reference_channel
('knee', 'extension', ('RF', 'VL', 'VM'), 'RF')
>>> make_task("elbow").agonists
('BB', 'BRA', 'BR')
"""

from __future__ import annotations

from dataclasses import dataclass, field

from synergysim.errors import InputError


@dataclass(frozen=True)
class JointConvention:
    """A named joint: how its coordinate is found, its positive angle and its tasks.

    ``coordinates``: names tried in order in a model; ``positive_angle``: what a positive angle
    is; ``directions``: task direction -> +1 when the direction is the positive angle's, -1 when
    opposite; ``agonists``: direction -> the channels that act in it (their share is the
    agonist share of :mod:`synergysim.evolve.compare`); ``reference_channel``: the paper's
    normalisation reference (RF for the knee, Feldotto et al. 2022).
    """

    name: str
    coordinates: tuple[str, ...]
    positive_angle: str
    default_task: str
    directions: dict[str, int]
    channels: tuple[str, ...]
    agonists: dict[str, tuple[str, ...]]
    reference_channel: str
    #: sign of the model coordinate in the convention when a model does not say otherwise
    #: (None: detected from the coordinate's range, as for the knee)
    default_angle_sign: int | None = 1


JOINTS: dict[str, JointConvention] = {
    "knee": JointConvention(
        "knee", ("knee_angle_r", "knee_flexion_r", "knee_r", "knee_angle", "knee_flexion", "knee_angle_l",
                 "knee_flexion_l"),
        "flexion", "extension", {"extension": -1, "flexion": 1},
        ("RF", "VL", "VM", "ST", "BF", "MG", "TA"),
        {"extension": ("RF", "VL", "VM"), "flexion": ("ST", "BF", "MG", "LG")}, "RF", None),
    "elbow": JointConvention(
        "elbow", ("r_elbow_flex", "elbow_flex_r", "elbow_flexion_r", "elbow_flexion", "elbow_flex", "elbow_r",
                  "r_elbow", "elbow", "l_elbow_flex", "elbow_flex_l"),
        "flexion", "flexion", {"flexion": 1, "extension": -1},
        ("BB", "BRA", "BR", "TB"), {"flexion": ("BB", "BRA", "BR"), "extension": ("TB",)}, "BB"),
    "ankle": JointConvention(
        "ankle", ("ankle_angle_r", "ankle_r", "ankle_angle", "ankle_flexion_r", "ankle_angle_l"),
        "dorsiflexion", "plantarflexion", {"plantarflexion": -1, "dorsiflexion": 1},
        ("MG", "LG", "SOL", "TA"), {"plantarflexion": ("MG", "LG", "SOL", "PL"), "dorsiflexion": ("TA",)}, "MG"),
    "hip": JointConvention(
        "hip", ("hip_flexion_r", "hip_flexion", "hip_r", "hip_flexion_l"),
        "flexion", "extension", {"extension": -1, "flexion": 1},
        ("GMAX", "ST", "BF", "RF"), {"extension": ("GMAX", "ST", "BF"), "flexion": ("RF",)}, "GMAX"),
}

#: Every direction name a task may have.
DIRECTIONS = tuple(sorted({d for j in JOINTS.values() for d in j.directions} | {"coordinate"}))


@dataclass(frozen=True)
class Task:
    """One study's task.

    Attributes
    ----------
    joint : str
        ``knee``, ``elbow``, ``ankle``, ``hip``, or the name of a model coordinate.
    coordinate : str or None
        The model coordinate when given by name (None: found by the joint's candidates).
    positive_angle : str
        What a positive angle is (``flexion``, ``dorsiflexion``, or ``coordinate``).
    positive : str
        The task's torque direction, reported positive (``extension``, ``plantarflexion``, ...,
        or ``coordinate``).
    torque_sign : {+1, -1}
        +1 when a torque in the task's direction increases the angle, -1 when it decreases it.
    channels : tuple of str
        The EMG channels, in the order of every activation array's last axis.
    reference_channel : str
        The paper's normalisation reference for this task.
    agonists : tuple of str
        The channels acting in the task's direction.
    """

    joint: str
    coordinate: str | None
    positive_angle: str
    positive: str
    torque_sign: int
    channels: tuple[str, ...]
    reference_channel: str
    agonists: tuple[str, ...] = field(default=())

    @property
    def is_knee(self) -> bool:
        return self.joint == "knee"

    def conventions(self, quantities: str = "torques N·m and moment arms m") -> str:
        """The conventions line of an output: what the angle is and which torque is positive (the
        knee's line as it always was)."""
        if self.is_knee and self.positive == "extension":
            return f"knee flexion deg (0 = straight); {quantities}, extension positive"
        angle = f"{self.positive_angle} positive" if self.positive_angle != "coordinate" else "the coordinate's sign"
        return f"{self.joint} angle deg ({angle}); {quantities}, {self.positive} positive"

    def describe(self) -> dict:
        """JSON-able: what every output says about its joint and sign."""
        return {"joint": self.joint, "coordinate": self.coordinate, "angle_positive": self.positive_angle,
                "positive": self.positive, "channels": list(self.channels),
                "reference_channel": self.reference_channel}


def joint_channels(joint: str) -> tuple[str, ...]:
    """A named joint's default channels (:data:`JOINTS`); () for a coordinate of no named joint.

    >>> joint_channels("elbow"), joint_channels("wrist_flexion")
    (('BB', 'BRA', 'BR', 'TB'), ())
    """
    convention = JOINTS.get(str(joint).lower())
    return () if convention is None else convention.channels


def parse_channels(channels, *, source: str = "channels") -> tuple[str, ...]:
    """A channel list (``"MG,LG,SOL"`` or a sequence) as a tuple of names, checked for repeats;
    surface-EMG names are made canonical (``lateral gastrocnemius`` -> ``LG``), others kept.

    >>> parse_channels("MG, LG,TA")
    ('MG', 'LG', 'TA')
    >>> parse_channels("RF,rect_fem_r")
    Traceback (most recent call last):
    ...
    synergysim.errors.InputError: channels: channel RF is given twice
    """
    from synergysim.recording import canonical_muscle_name

    if channels is None or channels == "" or channels == () or channels == []:
        return ()
    if isinstance(channels, str):
        items = [c.strip() for c in channels.split(",")]
    else:
        items = [str(c).strip() for c in channels]
    out = []
    for item in items:
        if not item:
            raise InputError(source, f"an empty channel name in {channels!r}")
        name = canonical_muscle_name(item) or item
        if name in out:
            raise InputError(source, f"channel {name} is given twice")
        out.append(name)
    return tuple(out)


def make_task(joint: str = "knee", *, task: str | None = None, channels=None, coordinate: str | None = None,
              reference_channel: str | None = None) -> Task:
    """The :class:`Task` of a joint (a named joint or a model coordinate) and a direction.

    ``task``: the direction of the task's torque (default: the joint's, :data:`JOINTS`);
    ``channels``: the EMG channel set (default: the joint's); ``coordinate``: the model
    coordinate, when the joint is a named one but the model names its coordinate otherwise.

    Examples
    --------
    A knee flexion task reports flexion torque positive; the knee's angle still grows with
    flexion, so a positive torque now drives the angle up (``torque_sign`` +1, extension -1):

    >>> flexion = make_task("knee", task="flexion")
    >>> flexion.positive, flexion.torque_sign, knee_task().torque_sign
    ('flexion', 1, -1)
    >>> make_task("ankle", channels="MG,LG,TA").conventions()
    'ankle angle deg (dorsiflexion positive); torques N·m and moment arms m, plantarflexion positive'
    >>> make_task("ankle", task="extension")
    Traceback (most recent call last):
    ...
    synergysim.errors.InputError: task: the ankle takes the tasks plantarflexion, dorsiflexion, but got 'extension'
    """
    if not isinstance(joint, str) or not joint.strip():
        raise InputError("joint", f"expected a joint (knee, elbow, ankle, hip) or a coordinate name, got {joint!r}")
    joint = joint.strip()
    convention = JOINTS.get(joint.lower())
    chosen = parse_channels(channels)
    if convention is None:  # a coordinate of no named joint: the model's own sign
        direction = task or "coordinate"
        if direction != "coordinate":
            raise InputError("task", f"a task on coordinate {joint!r} (no named joint) takes the coordinate's own "
                                     f"sign: task must be 'coordinate', got {direction!r}")
        if not chosen:
            raise InputError("channels", f"name the EMG channels of a task on coordinate {joint!r}")
        reference = reference_channel or chosen[0]
        return Task(joint, coordinate or joint, "coordinate", "coordinate", 1, chosen, reference, ())
    direction = task or convention.default_task
    if direction not in convention.directions:
        raise InputError("task", f"the {convention.name} takes the tasks {', '.join(convention.directions)}, "
                                 f"but got {direction!r}")
    chosen = chosen or convention.channels
    reference = reference_channel or (convention.reference_channel if convention.reference_channel in chosen
                                      else chosen[0])
    if reference not in chosen:
        raise InputError("reference_channel", f"{reference} is not one of the channels {', '.join(chosen)}")
    agonists = tuple(c for c in convention.agonists[direction] if c in chosen)
    return Task(convention.name, coordinate, convention.positive_angle, direction,
                convention.directions[direction], chosen, reference, agonists)


def knee_task() -> Task:
    """The paper's task: knee extension, RF VL VM ST BF MG TA, RF the reference."""
    return make_task("knee")


#: The name every table of a run holds the joint angle under while the run computes (degrees,
#: positive as the task's joint convention says); a run folder names it by the joint
#: (:func:`angle_column`).
TABLE_ANGLE_COLUMN = "knee_angle_deg"


def angle_column(joint: str) -> str:
    """The joint-angle column of a run folder's tables for a task on ``joint`` (degrees, positive
    as the joint's convention: :data:`JOINTS`, or the coordinate's own sign).

    >>> angle_column("knee"), angle_column("ankle")
    ('knee_angle_deg', 'ankle_angle_deg')
    """
    return f"{joint}_angle_deg"


def table_for_joint(table, joint: str):
    """``table`` (a pandas DataFrame) with its angle column named for ``joint``, as a run folder
    writes it: ``knee_angle_deg`` stays, an ankle study's becomes ``ankle_angle_deg``."""
    written = angle_column(joint)
    if written == TABLE_ANGLE_COLUMN or TABLE_ANGLE_COLUMN not in table.columns:
        return table
    return table.rename(columns={TABLE_ANGLE_COLUMN: written})


def table_from_joint(table, joint: str):
    """A run folder's ``table`` with its angle column named as while the run computes (the inverse
    of :func:`table_for_joint`)."""
    written = angle_column(joint)
    if written == TABLE_ANGLE_COLUMN or written not in table.columns:
        return table
    return table.rename(columns={written: TABLE_ANGLE_COLUMN})


def agonist_sets(task: Task) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The task's agonists (acting in its direction) and antagonists among its channels. The
    knee's extension: RF VL VM against ST BF MG (the paper's flexors; LG too when recorded).

    >>> agonist_sets(knee_task())
    (('RF', 'VL', 'VM'), ('ST', 'BF', 'MG'))
    """
    convention = JOINTS.get(task.joint)
    if convention is None:
        return task.agonists, ()
    opposite = tuple(c for d, group in convention.agonists.items() if d != task.positive for c in group
                     if c in task.channels)
    return task.agonists, opposite
