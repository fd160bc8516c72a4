"""The one door to OpenSim: imports it on first use and silences its logger.

OpenSim writes to stdout and to an ``opensim.log`` in the working directory unless told not to;
:func:`opensim_module` turns both off before anything else happens, so ``--json`` output stays one
clean JSON document and no log file appears.
"""

from __future__ import annotations

_SILENCED = False


def opensim_module():
    """The ``opensim`` module, imported and silenced (logger level ``Off``, no file sink)."""
    global _SILENCED
    import opensim

    if not _SILENCED:
        opensim.Logger.setLevelString("Off")
        try:
            opensim.Logger.removeFileSink()
        except Exception:  # pragma: no cover - older bindings without file sinks
            pass
        _SILENCED = True
    return opensim
