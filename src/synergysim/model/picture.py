"""A sagittal picture of the leg (the paper's Fig. 5): bones, muscle paths coloured by activation
(blue = 0 to red = 1) and the counter torque as an arrow at the knee."""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from synergysim.model._opensim import opensim_module


def _xy(vec):
    return np.array([vec.get(0), vec.get(1)])


def leg_geometry(model, angle_deg: float, activations: Mapping[str, float] | None = None) -> dict:
    """Positions in the sagittal plane (ground x, y in m) of the joint centres and muscle paths.

    Returns ``{"joints": {"hip", "knee", "ankle", "toe"}: (x, y), "muscles": {muscle: (n, 2)
    array}, "activations": {...}}``.
    """
    osim = opensim_module()
    angle = model.check_angle(angle_deg)
    values = model.check_activations(activations or {})
    osim_model = model.osim_model
    state = osim.State(model.state)
    model.set_knee_angle(state, angle)
    osim_model.realizePosition(state)
    joints = {}
    for key, names in (("hip", ("hip_r",)), ("knee", ("knee_r", "walker_knee_r")), ("ankle", ("ankle_r",)),
                       ("toe", ("mtp_r",))):
        for name in names:
            if osim_model.getJointSet().contains(name):
                joint = osim_model.getJointSet().get(name)
                joints[key] = _xy(joint.getChildFrame().getPositionInGround(state))
                break
    bodies = osim_model.getBodySet()
    if "toe" in joints and bodies.contains("toes_r"):
        toes = bodies.get("toes_r")
        joints["toe"] = _xy(toes.findStationLocationInGround(state, osim.Vec3(0.06, -0.01, 0.0)))
    paths = {}
    for muscle, name in model.muscle_names.items():
        path = osim_model.getMuscles().get(name).getGeometryPath().getCurrentPath(state)
        paths[muscle] = np.array([_xy(path.get(i).getLocationInGround(state)) for i in range(path.getSize())])
    return {"joints": joints, "muscles": paths, "activations": values, "angle_deg": angle}


def leg_picture(model, angle_deg: float, activations: Mapping[str, float] | None = None, *,
                counter_torque_nm: float | None = None, title: str | None = None):
    """The leg at ``angle_deg`` as a matplotlib Figure (sagittal plane, ground frame, m).

    Bones are grey lines between the joint centres, each muscle's path a line coloured by its
    activation (blue 0 -> red 1, the paper's colour code), the counter torque (N·m, positive =
    flexing) a yellow arc arrow at the knee.
    """
    from matplotlib import colormaps
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Arc, FancyArrowPatch

    geometry = leg_geometry(model, angle_deg, activations)
    joints, paths, values = geometry["joints"], geometry["muscles"], geometry["activations"]
    figure = Figure(figsize=(7, 5), layout="constrained")
    axes = figure.subplots()
    colour_map = colormaps["coolwarm"]
    norm = Normalize(0.0, 1.0)
    chain = [joints[k] for k in ("hip", "knee", "ankle", "toe") if k in joints]
    if chain:
        chain = np.array(chain)
        axes.plot(chain[:, 0], chain[:, 1], color="0.45", lw=6, solid_capstyle="round", zorder=1, label="bones")
        axes.plot(chain[:, 0], chain[:, 1], "o", color="0.2", ms=7, zorder=3)
    for muscle, points in paths.items():
        colour = colour_map(norm(values.get(muscle, 0.0)))
        axes.plot(points[:, 0], points[:, 1], color=colour, lw=2.5, zorder=2)
        axes.annotate(muscle, points[len(points) // 2], fontsize=8, color=colour, xytext=(3, 3),
                      textcoords="offset points")
    if "hip" in joints and "knee" in joints:  # the bed under the thigh, ending before the knee
        hip, knee = joints["hip"], joints["knee"]
        edge = hip[0] + 0.8 * (knee[0] - hip[0])
        axes.fill_between([hip[0] - 0.6, edge], hip[1] - 0.12, hip[1] - 0.08, color="0.85", zorder=0, label="bed")
    if counter_torque_nm is not None and "knee" in joints:
        knee = joints["knee"]
        radius = 0.07
        axes.add_patch(Arc(knee, 2 * radius, 2 * radius, theta1=200, theta2=340, color="gold", lw=3))
        start = knee + radius * np.array([math.cos(math.radians(200)), math.sin(math.radians(200))])
        end = knee + radius * np.array([math.cos(math.radians(340)), math.sin(math.radians(340))])
        tail, head = (start, end) if counter_torque_nm >= 0 else (end, start)
        axes.add_patch(FancyArrowPatch(tail, head, connectionstyle="arc3,rad=0.5", arrowstyle="-|>",
                                       mutation_scale=18, color="gold", lw=0))
        axes.annotate(f"counter torque {counter_torque_nm:.1f} N·m", knee, xytext=(10, -30),
                      textcoords="offset points", fontsize=9, color="darkgoldenrod")
    mappable = figure.colorbar(
        __import__("matplotlib.cm", fromlist=["ScalarMappable"]).ScalarMappable(norm=norm, cmap=colour_map),
        ax=axes, shrink=0.8,
    )
    mappable.set_label("activation")
    axes.set_aspect("equal")
    axes.set(xlabel="x (m)", ylabel="y (m)",
             title=title or f"Knee at {geometry['angle_deg']:g} deg flexion (supine)")
    return figure
