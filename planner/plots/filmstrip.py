"""A filmstrip of the board drawn in 3D: the seed paper's Figure 6 view.

The paper shows its board at the moments the roll about the long axis
reaches -90, -180, -270 and -360 deg.  `filmstrip_figure` draws one row of
such frames per flip (a measured attitude estimate, a planned simulation,
...), each frame the deck as a box in the world frame (z up), its grip side
dark with a red triangle pointing to the nose, the underside light, the nose
end face red.

Times are in seconds, angles in degrees, lengths in metres; quaternions are
scalar-first ``(w, x, y, z)``, body to world (spec section 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

import kickflip.planner.plots  # noqa: F401  (selects the Agg backend)
from kickflip.dynamics.board import Board
from kickflip.dynamics.rotations import (
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
    quat_to_euler_unwrapped_deg,
    quat_to_matrix,
    quat_to_rotvec,
)

#: the paper's Figure 6 moments: the roll passes these angles (deg)
ROLL_MOMENTS_DEG: tuple[float, ...] = (-90.0, -180.0, -270.0, -360.0)


def trick_moments(roll_deg: float, heading_deg: float | None = None) -> tuple[float, ...]:
    """The moments of a trick's filmstrip: the roll at a quarter, half, three quarters and all of
    its target (deg; a heelflip's are positive).  A shove-it (no roll) has none: its frames follow
    the heading (`filmstrip_figure` with ``angle="heading"``) at the same fractions of its target."""
    target = heading_deg if roll_deg == 0.0 and heading_deg is not None else roll_deg
    return tuple(target * k / 4.0 for k in (1, 2, 3, 4))


#: drawn deck thickness (m): a miniature 3D-printed deck is about a centimetre thick
DECK_THICKNESS_M = 0.012

_GRIP = "#262626"
_UNDERSIDE = "#e0b070"
_EDGE = "#8c5a2b"
_NOSE = "#d62728"
_NOSE_UNDER = "#f08080"


@dataclass(frozen=True)
class Flip:
    """An attitude history to draw: ``time_s`` (N,) s, ``quat`` (N, 4) body to world.

    ``roll_deg`` (N,) is the unwrapped ZYX roll used to find the moments; it is
    computed from ``quat`` when not given.  With ``end_label`` the filmstrip adds
    a last frame at the final sample, so a flip that stops short of -360 deg
    (a landing after less than a full turn) still shows how it ended.
    """

    label: str
    time_s: np.ndarray
    quat: np.ndarray
    roll_deg: np.ndarray | None = None
    #: an extra frame at the end of the history (e.g. "landing"), drawn when any flip has one
    end_label: str | None = None

    def roll(self) -> np.ndarray:
        if self.roll_deg is not None:
            return np.asarray(self.roll_deg, float)
        return quat_to_euler_unwrapped_deg(self.quat)[:, 0]


def crossing_times(
    time_s: np.ndarray, roll_deg: np.ndarray, targets_deg: Sequence[float] = ROLL_MOMENTS_DEG
) -> list[float | None]:
    """The first time (s) the roll reaches each target angle, or None if it never does.

    The roll starts on one side of a target; the moment is the first sample
    interval where it reaches or passes it, linearly interpolated inside that
    interval.  Targets are independent (a noisy roll that passes -90 twice
    gives the first passage).
    """
    t = np.asarray(time_s, float)
    r = np.asarray(roll_deg, float)
    if t.shape != r.shape or t.ndim != 1 or len(t) < 2:
        raise ValueError("time_s and roll_deg must be 1-D arrays of the same length (>= 2)")
    out: list[float | None] = []
    for target in targets_deg:
        side = np.sign(r[0] - target) or 1.0
        d = side * (r - target)  # > 0 before the passage
        hit = np.flatnonzero(d <= 0.0)
        if len(hit) == 0:
            out.append(None)
            continue
        k = int(hit[0])
        if k == 0:
            out.append(float(t[0]))
            continue
        frac = d[k - 1] / (d[k - 1] - d[k])
        out.append(float(t[k - 1] + frac * (t[k] - t[k - 1])))
    return out


def attitude_at(time_s: np.ndarray, quat: np.ndarray, t: float) -> np.ndarray:
    """The attitude at time ``t`` (s): spherical interpolation between the neighbouring samples."""
    time_s = np.asarray(time_s, float)
    quat = np.asarray(quat, float)
    k = int(np.clip(np.searchsorted(time_s, t, side="right") - 1, 0, len(time_s) - 2))
    frac = float(np.clip((t - time_s[k]) / (time_s[k + 1] - time_s[k]), 0.0, 1.0))
    q0, q1 = quat[k], quat[k + 1]
    if np.dot(q0, q1) < 0:
        q1 = -q1
    delta = quat_to_rotvec(quat_multiply(quat_conjugate(q0), q1))
    return quat_normalize(quat_multiply(q0, quat_from_rotvec(frac * delta)))


def deck_faces(
    board: Board, quat: np.ndarray, thickness_m: float = DECK_THICKNESS_M
) -> dict[str, np.ndarray]:
    """The deck's faces in the world frame (m), centred on the centre of mass.

    Keys: ``grip`` (+z body face), ``underside`` (-z), ``nose`` (+x end face),
    ``sides`` (the other three faces, (3, 4, 3)), ``arrow`` and ``arrow_under``
    (triangles on the grip and on the underside pointing to the nose).
    """
    hl, hw, ht = board.length_m / 2, board.width_m / 2, thickness_m / 2
    rot = quat_to_matrix(quat)

    def world(points: list[list[float]]) -> np.ndarray:
        return np.asarray(points, float) @ rot.T

    top = [[-hl, -hw, ht], [hl, -hw, ht], [hl, hw, ht], [-hl, hw, ht]]
    bottom = [[-hl, -hw, -ht], [-hl, hw, -ht], [hl, hw, -ht], [hl, -hw, -ht]]
    nose = [[hl, -hw, -ht], [hl, hw, -ht], [hl, hw, ht], [hl, -hw, ht]]
    tail = [[-hl, -hw, -ht], [-hl, -hw, ht], [-hl, hw, ht], [-hl, hw, -ht]]
    left = [[-hl, hw, -ht], [-hl, hw, ht], [hl, hw, ht], [hl, hw, -ht]]
    right = [[-hl, -hw, -ht], [hl, -hw, -ht], [hl, -hw, ht], [-hl, -hw, ht]]
    lift = ht * 1.15  # just above the grip so it is not hidden by it
    arrow = [[0.15 * hl, -0.55 * hw, lift], [0.85 * hl, 0.0, lift], [0.15 * hl, 0.55 * hw, lift]]
    arrow_under = [[0.15 * hl, 0.55 * hw, -lift], [0.85 * hl, 0.0, -lift], [0.15 * hl, -0.55 * hw, -lift]]
    return {
        "grip": world(top),
        "underside": world(bottom),
        "nose": world(nose),
        "sides": np.stack([world(tail), world(left), world(right)]),
        "arrow": world(arrow),
        "arrow_under": world(arrow_under),
    }


def _eye(view: tuple[float, float]) -> np.ndarray:
    """Unit vector from the scene towards the camera for an (elevation, azimuth) in degrees."""
    el, az = np.radians(view)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _facing(poly: np.ndarray, eye: np.ndarray) -> bool:
    """Whether a planar face (vertices counter-clockwise seen from outside) faces the camera."""
    normal = np.cross(poly[1] - poly[0], poly[2] - poly[0])
    return float(normal @ eye) > 0.0


def _draw_deck(ax, board: Board, quat: np.ndarray, view: tuple[float, float]) -> None:
    """The deck as a convex box: only the faces towards the camera are drawn (no depth-sorting artefacts)."""
    f = deck_faces(board, quat)
    eye = _eye(view)
    faces = [(f["grip"], _GRIP), (f["underside"], _UNDERSIDE), (f["nose"], _NOSE)]
    faces += [(side, _EDGE) for side in f["sides"]]
    visible = [(poly, c) for poly, c in faces if _facing(poly, eye)]
    marks = [(f["arrow"], _NOSE)] if _facing(f["grip"], eye) else []
    if _facing(f["underside"], eye):
        marks.append((f["arrow_under"], _NOSE_UNDER))
    # collections are drawn in the order added (a collection sorts its own polygons by depth,
    # which would hide a mark lying on a face, so the marks get their own collection, on top)
    ax.computed_zorder = False
    s = 0.55 * board.length_m
    ax.plot([0, 0], [0, 0], [-s, s], color="0.6", lw=0.6, ls=":")  # world vertical, behind the deck
    for group in (visible, marks):
        if group:
            ax.add_collection3d(
                Poly3DCollection(
                    [p for p, _ in group], facecolors=[c for _, c in group], edgecolors="k", linewidths=0.4
                )
            )


def filmstrip_figure(
    flips: Sequence[Flip],
    board: Board,
    targets_deg: Sequence[float] = ROLL_MOMENTS_DEG,
    title: str = "",
    view: tuple[float, float] = (18.0, 30.0),
    angle: str = "roll",
) -> Figure:
    """One row per flip, one 3D frame per target roll (the paper's Figure 6 view).

    Each frame shows the deck at the first moment its roll reaches the target,
    titled with the time and the ZYX pitch and yaw there; a flip that never
    reaches a target shows its closest approach, titled in red.  When any flip
    has an ``end_label`` a last column shows every flip's final sample.  ``view`` is the camera's
    (elevation, azimuth) in degrees; the default looks obliquely at the nose.  ``angle="heading"``:
    the moments are those of the heading (the unwrapped ZYX yaw, a shove-it's turn) instead.
    """
    if angle not in ("roll", "heading"):
        raise ValueError(f"angle must be 'roll' or 'heading', got {angle!r}")
    if not flips:
        raise ValueError("filmstrip_figure needs at least one flip")
    with_end = any(f.end_label for f in flips)
    n_cols = len(targets_deg) + int(with_end)
    fig = plt.figure(figsize=(2.7 * n_cols + 0.8, 2.9 * len(flips) + 0.7))
    half = 0.5 * board.length_m
    for i, flip in enumerate(flips):
        roll = flip.roll() if angle == "roll" else quat_to_euler_unwrapped_deg(flip.quat)[:, 2]
        times = crossing_times(flip.time_s, roll, targets_deg)
        for j in range(n_cols):
            ax = fig.add_subplot(len(flips), n_cols, i * n_cols + j + 1, projection="3d")
            ax.set_xlim(-half, half)
            ax.set_ylim(-half, half)
            ax.set_zlim(-half, half)
            ax.set_box_aspect((1, 1, 1))
            ax.view_init(elev=view[0], azim=view[1])
            ax.set_axis_off()
            if j == len(targets_deg):  # the end frame: every row has one (no empty frame)
                t = float(flip.time_s[-1])
                eul = _euler_near(flip, t)
                _draw_deck(ax, board, flip.quat[-1], view)
                ax.set_title(
                    f"{flip.end_label or 'end'} at {t:.3f} s\n"
                    f"{angle} {_deg(roll[-1])}°, pitch {_deg(eul[1])}°",
                    fontsize=9,
                    color="tab:blue",
                )
                continue
            target, t = targets_deg[j], times[j]
            if t is None:  # the board at its closest approach to the target, said in red
                k = int(np.argmin(roll)) if target < 0 else int(np.argmax(roll))
                _draw_deck(ax, board, flip.quat[k], view)
                ax.set_title(
                    f"{angle} {target:.0f}° not reached\nclosest {roll[k]:.0f}° at {flip.time_s[k]:.3f} s",
                    fontsize=9,
                    color="tab:red",
                )
            else:
                q = attitude_at(flip.time_s, flip.quat, t)
                eul = _euler_near(flip, t)
                _draw_deck(ax, board, q, view)
                other = f"yaw {_deg(eul[2])}°" if angle == "roll" else f"roll {_deg(eul[0])}°"
                ax.set_title(
                    f"{angle} {target:.0f}° at {t:.3f} s\npitch {_deg(eul[1])}°, {other}", fontsize=9
                )
            if j == 0:
                ax.text2D(
                    -0.08,
                    0.5,
                    flip.label,
                    transform=ax.transAxes,
                    rotation=90,
                    va="center",
                    ha="center",
                    fontsize=10,
                    fontweight="bold",
                )
    fig.suptitle(
        title or f"the board when its {angle} passes " + ", ".join(f"{t:.0f}" for t in targets_deg) + " deg",
        fontsize=11,
    )
    fig.text(
        0.5,
        0.005,
        "dark: grip side (+z body), light: underside; red triangles and red end face: the nose (+x body); "
        "dotted: world vertical",
        ha="center",
        fontsize=8,
        color="0.3",
    )
    fig.subplots_adjust(
        left=0.04, right=0.99, top=0.86 if len(flips) == 1 else 0.9, bottom=0.05, wspace=0.02, hspace=0.18
    )
    return fig


def _deg(value: float) -> str:
    """Whole degrees, without a "-0"."""
    return f"{round(value) + 0:d}"


def _euler_near(flip: Flip, t: float) -> np.ndarray:
    """ZYX angles (deg) at time ``t``: roll interpolated from the unwrapped history, pitch and yaw too."""
    eul = quat_to_euler_unwrapped_deg(flip.quat)
    return np.array([np.interp(t, flip.time_s, eul[:, k]) for k in range(3)])
