"""Batch runs of the whole pipeline: configuration, results store, unit cache, provenance, Dask.

``run_study(path, config)`` runs recordings -> trials -> activations -> knee torque -> evolved
patterns -> comparison over a study folder and returns a :class:`StudyResult`.
"""

from synergysim.study.config import default_config, load_config
from synergysim.study.runner import StudyResult, run_study

__all__ = ["StudyResult", "default_config", "load_config", "run_study"]
