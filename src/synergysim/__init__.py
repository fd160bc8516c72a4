"""synergysim: EMG-informed simulation of isometric knee extension.

Surface EMG -> muscle activations -> knee torque on an OpenSim Thelen2003 model -> the other
activation patterns (synergies) that produce the same torque. A re-implementation and extension
of Feldotto et al. (2022), "Evaluating Muscle Synergies with EMG Data and Physics Simulation in
the Neurorobotics Platform", Frontiers in Neurorobotics.

``import synergysim`` stays light: heavy dependencies (OpenSim, neo, Dask) load on first use.
"""

from __future__ import annotations

from synergysim.errors import InputError
from synergysim.recording import CANONICAL_MUSCLES, AuxSignal, Event, Recording, Study, canonical_muscle_name

__version__ = "0.1.0"

# name -> module that defines it, imported on first attribute access
_LAZY = {
    "read": "synergysim.io",
    "read_study": "synergysim.io",
    "run_study": "synergysim.study",
    "StudyResult": "synergysim.study",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'synergysim' has no attribute {name!r}")


__all__ = [
    "CANONICAL_MUSCLES", "AuxSignal", "Event", "InputError", "Recording", "Study",
    "canonical_muscle_name", *_LAZY,
]
