"""Which model muscles the EMG channels drive (one channel to many muscles).

A :class:`MuscleMap` holds one rule per model muscle: the channels whose mean is its activation.
The default rule (:func:`default_muscle_map`) recognises a muscle's anatomy by its name across
OpenSim's naming styles (gait2392 ``vas_lat_r``, Rajagopal 2016 ``vaslat_r``, lumped
``vasti_r``, ...):

- each channel drives its own muscle: RF rectus femoris, VL vastus lateralis, VM vastus medialis,
  ST semitendinosus, BF biceps femoris long head, MG medial gastrocnemius, TA tibialis anterior;
- muscles no surface electrode reaches follow their synergists: vastus intermedius and a lumped
  vasti muscle = mean(VL, VM); semimembranosus = ST; biceps femoris short head = BF; lumped
  hamstrings = mean(ST, BF); lateral gastrocnemius and a lumped gastrocnemius = MG;
- every other muscle is not driven (activation 0; its passive force still counts).

A user mapping (a dict or a TOML file, :func:`load_muscle_map`) replaces the rule of any muscle it
names. Nothing here imports OpenSim: the map sees muscle names only.
"""

from __future__ import annotations

import difflib
import re
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from synergysim.errors import InputError
from synergysim.recording import CANONICAL_MUSCLES, MUSCLE_LONG_NAMES, SURFACE_CHANNELS, canonical_muscle_name

#: Anatomical roles recognised in model muscle names (lower case, side suffix removed, no
#: punctuation), most specific first. gait2392 / Arnold 2010 / Rajagopal 2016 / gait10dof18musc /
#: Arm26 (Holzbaur et al. 2005) names and spelled-out names.
_ROLE_PATTERNS: tuple[tuple[str, str], ...] = (
    ("rectus_femoris", r"^(rectfem|recfem|rectusfemoris|rf)$"),
    ("vastus_lateralis", r"^(vaslat|vastuslateralis|vastuslat|vl)$"),
    ("vastus_medialis", r"^(vasmed|vastusmedialis|vastusmed|vm|vmo)$"),
    ("vastus_intermedius", r"^(vasint|vastusintermedius|vastusint|vi)$"),
    ("vasti", r"^(vasti|vastus|vas)$"),
    ("semitendinosus", r"^(semiten|semitend|semitendinosus|st)$"),
    ("semimembranosus", r"^(semimem|semimembranosus|sm)$"),
    ("biceps_femoris_long", r"^(bifemlh|bflh|bicfemlh|bicepsfemorislonghead|bicepsfemorislong|bfl)$"),
    ("biceps_femoris_short", r"^(bifemsh|bfsh|bicfemsh|bicepsfemorisshorthead|bicepsfemorisshort|bfs)$"),
    ("hamstrings", r"^(hamstrings|hamstring|hams|ham)$"),
    ("medial_gastrocnemius", r"^(medgas|gasmed|gastrocmed|gastrocnemiusmedialis|medialgastrocnemius|mg|gm)$"),
    ("lateral_gastrocnemius", r"^(latgas|gaslat|gastroclat|gastrocnemiuslateralis|lateralgastrocnemius|lg)$"),
    ("gastrocnemius", r"^(gastroc|gastrocnemius|gas|gastrocnemii)$"),
    ("tibialis_anterior", r"^(tibant|tibialisanterior|ta)$"),
    ("soleus", r"^(soleus|sol)$"),
    ("peroneus_longus", r"^(perlong|peroneuslongus|fibularislongus|fiblong|pl)$"),
    ("peroneus_brevis", r"^(perbrev|peroneusbrevis|fibularisbrevis|fibbrev|pb)$"),
    ("gluteus_maximus", r"^(glutmax|gluteusmaximus|glmax|gmax)\d?$"),
    ("biceps_brachii_long", r"^(biclong|bicepslong|bicepsbrachiilong|bicepsbrachiilonghead|bbl)$"),
    ("biceps_brachii_short", r"^(bicshort|bicepsshort|bicepsbrachiishort|bicepsbrachiishorthead|bbs)$"),
    ("biceps_brachii", r"^(bicepsbrachii|bicbrachii|bic|bb)$"),
    ("brachialis", r"^(brachialis|brach|bra)$"),
    ("brachioradialis", r"^(brachioradialis|brachiorad|brd|br)$"),
    ("triceps_long", r"^(trilong|tricepslong|tricepsbrachiilong|tricepslonghead|tbl)$"),
    ("triceps_lateral", r"^(trilat|tricepslat|tricepslateral|tricepsbrachiilateral|tricepslateralhead)$"),
    ("triceps_medial", r"^(trimed|tricepsmed|tricepsmedial|tricepsbrachiimedial|tricepsmedialhead)$"),
    ("triceps_brachii", r"^(tricepsbrachii|triceps|tri|tb)$"),
)

#: The default rule: each role's choices of channels (activation = their mean), the first whose
#: channels are all in the task's channel set is used; a role none of whose choices is there is
#: not driven. Each channel drives its own muscle; muscles no surface electrode reaches follow
#: their synergists (vastus intermedius the other vasti, semimembranosus ST, the biceps femoris
#: short head BF, the lateral gastrocnemius MG unless LG is recorded, peroneus brevis PL).
DEFAULT_CHANNELS: dict[str, tuple[tuple[str, ...], ...]] = {
    "rectus_femoris": (("RF",),),
    "vastus_lateralis": (("VL",),),
    "vastus_medialis": (("VM",),),
    "vastus_intermedius": (("VL", "VM"), ("VL",), ("VM",)),
    "vasti": (("VL", "VM"), ("VL",), ("VM",)),
    "semitendinosus": (("ST",),),
    "semimembranosus": (("ST",),),
    "biceps_femoris_long": (("BF",),),
    "biceps_femoris_short": (("BF",),),
    "hamstrings": (("ST", "BF"), ("ST",), ("BF",)),
    "medial_gastrocnemius": (("MG",), ("LG",)),
    "lateral_gastrocnemius": (("LG",), ("MG",)),
    "gastrocnemius": (("MG", "LG"), ("MG",), ("LG",)),
    "tibialis_anterior": (("TA",),),
    "soleus": (("SOL",),),
    "peroneus_longus": (("PL",),),
    "peroneus_brevis": (("PL",),),
    "gluteus_maximus": (("GMAX",),),
    "biceps_brachii_long": (("BB",),),
    "biceps_brachii_short": (("BB",),),
    "biceps_brachii": (("BB",),),
    "brachialis": (("BRA",),),
    "brachioradialis": (("BR",),),
    "triceps_long": (("TB",),),
    "triceps_lateral": (("TB",),),
    "triceps_medial": (("TB",),),
    "triceps_brachii": (("TB",),),
}

#: The muscles under each channel's electrode (its own muscles; the first is the one named).
PRIMARY_ROLES: dict[str, tuple[str, ...]] = {
    "RF": ("rectus_femoris",), "VL": ("vastus_lateralis",), "VM": ("vastus_medialis",),
    "ST": ("semitendinosus",), "BF": ("biceps_femoris_long",), "MG": ("medial_gastrocnemius",),
    "TA": ("tibialis_anterior",), "LG": ("lateral_gastrocnemius",), "SOL": ("soleus",),
    "PL": ("peroneus_longus",), "GMAX": ("gluteus_maximus",),
    "BB": ("biceps_brachii_long", "biceps_brachii_short", "biceps_brachii"), "BRA": ("brachialis",),
    "BR": ("brachioradialis",), "TB": ("triceps_long", "triceps_lateral", "triceps_medial", "triceps_brachii"),
}
#: The muscle under each channel's electrode (first of its own).
PRIMARY_ROLE = {channel: roles[0] for channel, roles in PRIMARY_ROLES.items()}

_SIDE = re.compile(r"[_\s-]?(r|l|right|left)$", re.IGNORECASE)


def muscle_side(name: str) -> str | None:
    """``"r"``, ``"l"`` or None from a name's side suffix (``vas_lat_r`` -> ``"r"``).

    >>> muscle_side("vas_lat_r"), muscle_side("vaslat_l"), muscle_side("psoas")
    ('r', 'l', None)
    """
    match = _SIDE.search(name)
    if match is None or match.start() == 0:
        return None
    return match.group(1).lower()[0]


def muscle_role(name: str) -> str | None:
    """The anatomical role of a model muscle name, or None (``"vaslat_r"`` -> ``"vastus_lateralis"``).

    Naming styles differ between models (gait2392, Rajagopal 2016, spelled out); the role does not:

    >>> muscle_role("rect_fem_r"), muscle_role("recfem_r"), muscle_role("RectusFemoris_r")
    ('rectus_femoris', 'rectus_femoris', 'rectus_femoris')
    >>> muscle_role("bifemsh_r"), muscle_role("psoas_r")
    ('biceps_femoris_short', None)
    """
    base = name
    if muscle_side(name) is not None:
        base = _SIDE.sub("", name)
    key = re.sub(r"[^a-z0-9]", "", base.lower())
    for role, pattern in _ROLE_PATTERNS:
        if re.match(pattern, key):
            return role
    return None


@dataclass(frozen=True)
class MuscleMap:
    """Channel -> model-muscle rules: ``rules[model_muscle]`` = channels whose mean drives it.

    ``origin[model_muscle]`` says where each rule came from (``"default: vastus_intermedius"``,
    ``"channel"`` for a channel that is the muscle's own name, or ``"user"``); ``ignored`` lists
    channels the user explicitly left unplaced; ``task_channels`` the task's channel set, the
    order of every activation array's last axis; ``actions`` (set by the joint model) each muscle
    crossing the joint -> +1 if it acts in the task's direction, -1 if against it.
    """

    rules: dict[str, tuple[str, ...]]
    origin: dict[str, str]
    model_muscles: tuple[str, ...]
    ignored: tuple[str, ...] = ()
    task_channels: tuple[str, ...] = CANONICAL_MUSCLES
    actions: dict[str, int] | None = None
    channel_actions: dict[str, int] | None = None

    @property
    def channels(self) -> tuple[str, ...]:
        """Channels that drive at least one model muscle, in the task's channel order."""
        used = {c for channels in self.rules.values() for c in channels}
        return tuple(m for m in self.task_channels if m in used)

    def own_muscle(self, channel: str) -> str | None:
        """The muscle that is the channel's own (the electrode's muscle): the default rule's
        muscle of that name (``semiten_r`` for ST, not ``semimem_r``), else a muscle the channel
        drives alone, else the first it drives with others (a lumped ``vasti_r``)."""
        driven = self.channel_muscles(channel)
        roles = PRIMARY_ROLES.get(channel, ())
        own = [m for m in driven if self.origin.get(m) in {f"default: {r}" for r in roles} | {"channel"}]
        alone = [m for m in driven if self.rules[m] == (channel,)]
        return (own or alone or list(driven) or [None])[0]

    def channel_muscles(self, channel: str) -> tuple[str, ...]:
        """The model muscles a channel drives (alone or with others)."""
        return tuple(m for m, channels in self.rules.items() if channel in channels)

    def matrix(self, muscles) -> np.ndarray:
        """Weights W of shape (len(muscles), n_channels): model activations = W @ channel
        activations (channels in :attr:`task_channels` order)."""
        weights = np.zeros((len(muscles), len(self.task_channels)))
        for i, muscle in enumerate(muscles):
            channels = self.rules.get(muscle, ())
            for channel in channels:
                weights[i, self.task_channels.index(channel)] += 1.0 / len(channels)
        return weights

    def model_activations(self, channel_values: Mapping[str, float]) -> dict[str, float]:
        """Every model muscle's activation from channel activations (channel names -> [0, 1]).

        An active channel (activation > 0) the map cannot place is an :class:`InputError` naming
        it and the model's candidate muscles: it is never dropped. (A channel at 0 that drives
        nothing changes nothing.)
        """
        unplaced = [c for c, v in channel_values.items() if v > 0 and c not in self.channels and c not in self.ignored]
        if unplaced:
            channel = unplaced[0]
            raise InputError("activations", f"channel {channel} drives no muscle of this model that crosses the "
                             f"joint; candidates: {', '.join(self.candidates(channel)) or 'none'}; "
                             f"map it with muscle_map (--muscle-map) or leave it out")
        out = {}
        for muscle in self.model_muscles:
            channels = self.rules.get(muscle, ())
            out[muscle] = float(np.mean([channel_values.get(c, 0.0) for c in channels])) if channels else 0.0
        return out

    def candidates(self, channel: str, n: int = 5) -> list[str]:
        """The unmapped model muscles that could be the channel's: those crossing the joint that
        act as the channel's muscle does (when :attr:`actions` and the channel's action are known:
        flexors for ST/BF on the knee, extensors for RF/VL/VM, ...), closest in name first."""
        free = [m for m in self.model_muscles if m not in self.rules]
        if self.actions is not None:
            free = [m for m in free if m in self.actions]
            action = (self.channel_actions or {}).get(channel)
            if action is not None:
                free = [m for m in free if self.actions[m] == action]
        spelled = MUSCLE_LONG_NAMES.get(channel, channel)
        spelled = re.sub(r"[^a-z]", "", spelled.split("(")[0].lower())
        scored = sorted(free, key=lambda m: -difflib.SequenceMatcher(None, spelled,
                                                                       re.sub(r"[^a-z]", "", m.lower())).ratio())
        return scored[:n]

    def to_dict(self) -> dict:
        """JSON-able: ``{model_muscle: {"channels": [...], "origin": ...}}`` for driven muscles."""
        return {m: {"channels": list(c), "origin": self.origin[m]} for m, c in self.rules.items()}

    def describe(self) -> list[str]:
        """One line per driven muscle, e.g. ``"vasint_r = mean(VL, VM)  (default: vastus_intermedius)"``."""
        lines = []
        for muscle, channels in self.rules.items():
            rule = channels[0] if len(channels) == 1 else f"mean({', '.join(channels)})"
            lines.append(f"{muscle} = {rule or '0'}  ({self.origin[muscle]})")
        return lines


def default_muscle_map(model_muscles, *, side: str | None = None, channels=CANONICAL_MUSCLES) -> MuscleMap:
    """The default rule over a model's muscle names (module docstring) for a channel set.

    ``side`` (``"r"``/``"l"``): when given, muscles named for the other side are not driven (the
    joint studied is on ``side``). When two muscles share a role (e.g. a model with both
    ``vasti_r`` and ``vas_lat_r``) both follow the rule. A channel that is not a surface-EMG
    channel but a model muscle's own name drives that muscle alone.

    Examples
    --------
    The vastus intermedius, which no surface electrode reaches, follows VL and VM; the left leg is
    not driven when the knee studied is the right one:

    >>> muscles = ["rect_fem_r", "vas_lat_r", "vas_med_r", "vas_int_r", "rect_fem_l"]
    >>> leg = default_muscle_map(muscles, side="r")
    >>> leg.describe()[3]
    'vas_int_r = mean(VL, VM)  (default: vastus_intermedius)'
    >>> activations = leg.model_activations({"RF": 1.0, "VL": 0.4, "VM": 0.8})
    >>> round(activations["vas_int_r"], 6), activations["rect_fem_l"]
    (0.6, 0.0)
    """
    channels = tuple(channels)
    available = set(channels)
    rules, origin = {}, {}
    for name in model_muscles:
        if name in available:
            rules[name] = (name,)
            origin[name] = "channel"
            continue
        if side is not None and muscle_side(name) not in (None, side):
            continue
        role = muscle_role(name)
        if role is None:
            continue
        choice = next((option for option in DEFAULT_CHANNELS[role] if available.issuperset(option)), None)
        if choice is not None:
            rules[name] = choice
            origin[name] = f"default: {role}"
    unknown = [c for c in channels if c not in SURFACE_CHANNELS and c not in model_muscles]
    if unknown:
        raise InputError("channels", f"{unknown[0]!r} is neither a surface-EMG channel "
                                     f"({', '.join(SURFACE_CHANNELS)}) nor a muscle of the model")
    return MuscleMap(rules=rules, origin=origin, model_muscles=tuple(model_muscles), task_channels=channels)


def _channel(label, source, channels) -> str:
    channel = canonical_muscle_name(str(label)) or str(label)
    if channel not in channels:
        raise InputError(source, f"{label!r} is not one of the channels {', '.join(channels)}")
    return channel


#: The entries a muscle map (a dict, or a TOML file's top level) may hold besides muscle names.
MAP_SECTIONS = ("muscles", "ignore")


def apply_user_map(base: MuscleMap, user: Mapping, *, source="muscle_map") -> MuscleMap:
    """``base`` with the rules of the muscles ``user`` names replaced.

    ``user``: ``{model_muscle: channel | [channels]}``; an empty list leaves the muscle undriven.
    ``{"ignore": [channels]}`` accepts channels that drive nothing; a channel both ignored and
    mapped is an error.
    """
    if not isinstance(user, Mapping):
        raise InputError(source, "a muscle map is a table model_muscle = channel or [channels]")
    rules, origin = dict(base.rules), dict(base.origin)
    ignored = list(base.ignored)
    mapped = set()
    for muscle, value in user.items():
        if muscle == "ignore":
            values = [value] if isinstance(value, str) else list(value)
            ignored += [_channel(v, source, base.task_channels) for v in values]
            continue
        if isinstance(value, Mapping):
            raise InputError(source, f"unknown section [{muscle}] in the muscle map; it takes a [muscles] table "
                                     "(model_muscle = channel or [channels]) and ignore = [channels]")
        if muscle not in base.model_muscles:
            close = difflib.get_close_matches(muscle, base.model_muscles, n=5, cutoff=0.4)
            raise InputError(source, f"the model has no muscle {muscle!r}"
                             + (f" (closest: {', '.join(close)})" if close else ""))
        values = [value] if isinstance(value, str) else value
        if not isinstance(values, (list, tuple)):
            raise InputError(source, f"{muscle}: expected a channel or a list of channels, got {value!r}")
        channels = tuple(_channel(v, source, base.task_channels) for v in values)
        if len(set(channels)) != len(channels):
            raise InputError(source, f"{muscle}: a channel is named twice in {list(values)}")
        mapped.update(channels)
        if channels:
            rules[muscle] = channels
            origin[muscle] = "user"
        else:
            rules.pop(muscle, None)
            origin.pop(muscle, None)
    both = [c for c in ignored if c in mapped]
    if both:
        raise InputError(source, f"channel {both[0]} is both in ignore and mapped to a muscle")
    return replace(base, rules=rules, origin=origin, ignored=tuple(ignored))


def load_muscle_map(path) -> dict:
    """A user muscle map from TOML: a ``[muscles]`` table (or top-level keys) of
    ``model_muscle = "VL"`` or ``model_muscle = ["VL", "VM"]`` (mean), ``[]`` for undriven, and an
    optional ``ignore = ["TA"]`` of channels the model need not place."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "muscle map file not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError(path, f"not a valid TOML muscle map ({error})") from None
    if "muscles" in data:
        extra = [k for k in data if k not in MAP_SECTIONS]
        if extra:
            raise InputError(path, f"unknown entry {extra[0]!r} in the muscle map; it takes a [muscles] table "
                                   "and ignore = [channels]")
    table = data.get("muscles", data)
    if not isinstance(table, dict):
        raise InputError(path, "the [muscles] entry must be a table")
    if "ignore" in data and "muscles" in data:
        table = {**table, "ignore": data["ignore"]}
    return table


def resolve_user_map(muscle_map) -> dict | None:
    """A user map given as None, a mapping or a TOML path, as a plain dict (or None)."""
    if muscle_map is None or muscle_map == {} or muscle_map == "":
        return None
    if isinstance(muscle_map, Mapping):
        return dict(muscle_map)
    return load_muscle_map(muscle_map)
