"""A sagittal picture of the leg (the paper's Fig. 5): bones, muscle paths coloured by activation
(blue = 0 to red = 1) and the counter torque as an arrow at the knee.

Two steps, so that a picture can be drawn without OpenSim:

- :func:`leg_geometry` asks the OpenSim model where the joint centres and muscle paths are at a
  knee angle and returns a plain, JSON-able document (what :meth:`KneeModel.leg_geometry` gives
  and a study run stores in ``OUT/leg_geometry.json``);
- :func:`draw_leg` draws such a document with matplotlib only.

:func:`leg_picture` does both.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np


def _xy(vec) -> list[float]:
    return [float(vec.get(0)), float(vec.get(1))]


def _posed(model, angle_deg: float, activations):
    """(checked angle, every model muscle's activation, a copy of the model's State at the angle,
    positions realised)."""
    from synergysim.model._opensim import opensim_module

    angle = model.check_angle(angle_deg)
    driven = model.model_activations(activations or {})
    state = opensim_module().State(model.state)
    model.set_angle(state, angle)
    model.osim_model.realizePosition(state)
    return angle, driven, state


def _muscle_paths(model, state) -> dict[str, list[list[float]]]:
    """Each driven muscle's path points in the ground frame (x, y, m) in ``state``."""
    muscles = model.osim_model.getMuscles()
    paths = {}
    for name in model.muscle_map.rules:
        path = muscles.get(name).getGeometryPath().getCurrentPath(state)
        paths[name] = [_xy(path.get(i).getLocationInGround(state)) for i in range(path.getSize())]
    return paths


def leg_geometry(model, angle_deg: float, activations: Mapping[str, float] | None = None) -> dict:
    """Positions in the sagittal plane (ground x, y in m) of the joint centres and muscle paths.

    Parameters
    ----------
    model : KneeModel
    angle_deg : float
        Knee flexion, degrees (0 = straight); must lie in ``model.angle_range_deg``.
    activations : mapping, optional
        Channel (RF VL VM ST BF MG TA) -> activation in [0, 1]; missing channels 0.

    Returns
    -------
    dict
        JSON-able: ``{"angle_deg": float, "joints": {"hip", "knee", "ankle", "toe": [x, y]},
        "muscles": {model muscle: [[x, y], ...]}, "activations": {model muscle: float},
        "labels": {model muscle: channel}}``, with every model muscle the channels drive
        (:attr:`KneeModel.muscle_map`); ``labels`` names each channel's own muscle.
    """
    from synergysim.model._opensim import opensim_module

    osim = opensim_module()
    angle, driven, state = _posed(model, angle_deg, activations)
    osim_model = model.osim_model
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
    paths = _muscle_paths(model, state)
    # draw with gravity pointing down the page: a loaded standing model lies supine by its
    # gravity turned posterior (load_model), so its frame is turned to match
    g = osim_model.getGravity()
    turn = -math.pi / 2 - math.atan2(g.get(1), g.get(0)) if (g.get(0) or g.get(1)) else 0.0
    if abs(turn) > 1e-9:
        c, s_ = math.cos(turn), math.sin(turn)
        joints = {k: [c * x - s_ * y, s_ * x + c * y] for k, (x, y) in joints.items()}
        paths = {k: [[c * x - s_ * y, s_ * x + c * y] for x, y in points] for k, points in paths.items()}
    return {"angle_deg": float(angle), "joints": joints, "muscles": paths,
            "activations": {name: float(driven.get(name, 0.0)) for name in paths},
            "labels": {muscle: channel for channel, muscle in model.muscle_names.items() if muscle in paths}}


def segment_geometry(model, angle_deg: float, activations: Mapping[str, float] | None = None) -> dict:
    """The segment picture of a joint other than the knee, as a :func:`leg_geometry` document:
    the joint centre (``"knee"`` key, where :func:`draw_leg` puts the counter torque), the proximal
    segment's origin (``"hip"``) and the distal segment along its mass centre (``"ankle"``, twice
    the centre-to-mass-centre distance), and the driven muscles' paths; no bed (``"bed": False``)."""
    from synergysim.model._opensim import opensim_module

    osim = opensim_module()
    angle, driven, state = _posed(model, angle_deg, activations)
    osim_model = model.osim_model
    owner = None
    joints_set = osim_model.getJointSet()
    for i in range(joints_set.getSize()):
        joint = joints_set.get(i)
        if any(joint.get_coordinates(k).getName() == model.coordinate for k in range(joint.numCoordinates())):
            owner = joint
            break
    centre = np.array(_xy(owner.getParentFrame().getPositionInGround(state)))
    proximal = np.array(_xy(owner.getParentFrame().findBaseFrame().getPositionInGround(state)))
    child = osim.Body.safeDownCast(owner.getChildFrame().findBaseFrame())
    distal = np.array(_xy(child.findStationLocationInGround(state, child.getMassCenter())))
    for _ in range(3):  # a small child (the talus) shows the segment beyond it (the foot)
        if np.linalg.norm(distal - centre) > 0.03:
            break
        after = next((joints_set.get(i) for i in range(joints_set.getSize())
                      if joints_set.get(i).getParentFrame().findBaseFrame().getName() == child.getName()), None)
        if after is None:
            break
        child = osim.Body.safeDownCast(after.getChildFrame().findBaseFrame())
        distal = np.array(_xy(child.findStationLocationInGround(state, child.getMassCenter())))
    distal = centre + 2.0 * (distal - centre)
    if np.linalg.norm(proximal - centre) < 1e-6:  # the joint at its parent's origin: mirror the distal segment
        proximal = centre - 0.5 * (distal - centre)
    paths = _muscle_paths(model, state)
    return {"angle_deg": float(angle), "joint": model.joint, "bed": False,
            "joints": {"hip": proximal.tolist(), "knee": centre.tolist(), "ankle": distal.tolist()},
            "muscles": paths, "activations": {name: float(driven.get(name, 0.0)) for name in paths},
            "labels": {muscle: channel for channel, muscle in model.muscle_names.items() if muscle in paths}}


#: Where each muscle's name is written: (fraction of its path's length from the origin, the segment
#: it runs along, +1 anterior / -1 posterior side of that segment), so names sit beside their
#: muscle and muscles sharing a stretch of thigh or shank are named at different places.
_LABEL_AT = {"RF": (0.25, "thigh", 1), "VL": (0.45, "thigh", 1), "VM": (0.7, "thigh", 1),
             "ST": (0.25, "thigh", -1), "BF": (0.5, "thigh", -1), "MG": (0.45, "shank", -1),
             "TA": (0.55, "shank", 1)}


def _segment_normal(joints, segment: str, side: int) -> np.ndarray:
    """Unit normal of the thigh (hip -> knee) or shank (knee -> ankle) in the picture, on the
    anterior (+1: the segment's direction turned counter-clockwise; up for a supine leg) or
    posterior (-1) side."""
    ends = ("hip", "knee") if segment == "thigh" else ("knee", "ankle")
    if not all(k in joints for k in ends):
        return np.array([0.0, float(side)])
    direction = np.asarray(joints[ends[1]]) - np.asarray(joints[ends[0]])
    length = float(np.linalg.norm(direction)) or 1.0
    return side * np.array([-direction[1], direction[0]]) / length


def label_place(joints, points, label: str, placed: list) -> tuple[np.ndarray, np.ndarray, float]:
    """Where the leg picture names a muscle: ``(anchor, normal, offset)``, the point along its
    path (``points``, m) the name is tied to, the unit normal it moves away along and how far
    (typographic points: 11, plus 11 for each name already placed close by on the same side, so
    names do not collide). ``placed`` holds the names placed so far and is extended with this one
    (the page's SVG, :func:`synergysim.report.charts.leg_chart`, places them the same way)."""
    fraction, segment, side = _LABEL_AT.get(label, (0.5, "thigh", 1))
    anchor = _point_along(np.asarray(points, dtype=float), fraction)
    normal = _segment_normal(joints, segment, side)
    crowd = sum(1 for other, other_normal in placed
                if other_normal == tuple(normal) and np.linalg.norm(other - anchor) < 0.1)
    placed.append((anchor, tuple(normal)))
    return anchor, normal, 11.0 + 11.0 * crowd


def _point_along(points, fraction: float) -> np.ndarray:
    """The point at ``fraction`` of a polyline's length from its first point."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if len(steps) == 0 or steps.sum() == 0:
        return points[0]
    distance = fraction * steps.sum()
    cumulative = np.concatenate([[0.0], np.cumsum(steps)])
    index = int(np.clip(np.searchsorted(cumulative, distance) - 1, 0, len(steps) - 1))
    t = (distance - cumulative[index]) / steps[index] if steps[index] else 0.0
    return points[index] + t * (points[index + 1] - points[index])


def leg_picture(model, angle_deg: float, activations: Mapping[str, float] | None = None, *,
                counter_torque_nm: float | None = None, title: str | None = None):
    """The leg of ``model`` at ``angle_deg`` as a matplotlib Figure: :func:`draw_leg` of
    :func:`leg_geometry`."""
    return draw_leg(leg_geometry(model, angle_deg, activations), counter_torque_nm=counter_torque_nm, title=title)


def draw_leg(geometry: Mapping, *, counter_torque_nm: float | None = None, title: str | None = None):
    """A leg geometry document (:func:`leg_geometry`) as a matplotlib Figure (sagittal plane,
    ground frame, m); needs no OpenSim.

    Bones are grey lines between the joint centres, each muscle's path a line coloured by its
    activation (blue 0 -> red 1, the paper's colour code) and named by the channel that drives it,
    the counter torque (N·m, positive = flexing) a yellow arc arrow at the knee.
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Arc, FancyArrowPatch

    joints = {key: np.asarray(xy, dtype=float) for key, xy in geometry["joints"].items()}
    paths = {name: np.asarray(points, dtype=float).reshape(-1, 2) for name, points in geometry["muscles"].items()}
    values = geometry.get("activations", {})
    labels = geometry.get("labels", {})
    # limits around the leg (joints and muscle paths, 0.12 m margin), the figure shaped to match so
    # that with equal axes (1 m = 1 m both ways) the leg is not squashed into a thin strip
    points = np.vstack([np.array(list(joints.values())).reshape(-1, 2), *paths.values()])
    low, high = points.min(axis=0) - 0.12, points.max(axis=0) + 0.12
    span = high - low
    width_in = 8.0
    height_in = float(np.clip(width_in * 0.8 * span[1] / span[0] + 1.4, 3.2, 7.0))
    figure = Figure(figsize=(width_in, height_in), layout="constrained")
    axes = figure.subplots()
    colour_map = colormaps["coolwarm"]
    norm = Normalize(0.0, 1.0)
    chain = [joints[k] for k in ("hip", "knee", "ankle", "toe") if k in joints]
    if chain:
        chain = np.array(chain)
        axes.plot(chain[:, 0], chain[:, 1], color="0.45", lw=6, solid_capstyle="round", zorder=1, label="bones")
        axes.plot(chain[:, 0], chain[:, 1], "o", color="0.2", ms=7, zorder=3)
    placed: list[tuple[np.ndarray, tuple]] = []
    for muscle, points_m in paths.items():
        colour = colour_map(norm(float(values.get(muscle, 0.0))))
        label = labels.get(muscle)
        axes.plot(points_m[:, 0], points_m[:, 1], color=colour, lw=2.5 if label else 1.5, zorder=2)
        if label is None:  # a muscle that follows its synergists (vastus intermedius, ...): drawn thinner, not named
            continue
        anchor, normal, distance = label_place(joints, points_m, label, placed)  # stacked where names would collide
        axes.annotate(label, anchor, fontsize=9, fontweight="bold", color=colour,
                      xytext=tuple(distance * normal), textcoords="offset points", ha="center", va="center", zorder=4)
    if "hip" in joints and "knee" in joints and geometry.get("bed", True):  # the bed under the thigh, ending before the knee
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
        # named in a corner (not beside the knee, where the muscle labels are)
        axes.text(0.99, 0.97, f"counter torque at the {geometry.get('joint', 'knee')} (yellow arrow): "
                  f"{counter_torque_nm:.1f} N·m",
                  transform=axes.transAxes, ha="right", va="top", fontsize=9, color="darkgoldenrod", zorder=5)
    colour_bar = figure.colorbar(ScalarMappable(norm=norm, cmap=colour_map), ax=axes, shrink=0.8, fraction=0.04, pad=0.02)
    colour_bar.set_label("activation")
    axes.set_aspect("equal", adjustable="box")
    axes.set_xlim(low[0], high[0])
    axes.set_ylim(low[1], high[1])
    axes.set(xlabel="x (m)", ylabel="y (m)",
             title=title or f"Knee at {float(geometry['angle_deg']):g} deg flexion (supine)")
    return figure
