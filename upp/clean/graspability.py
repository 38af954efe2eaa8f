"""Fast Graspability Evaluation (Domae et al., ICRA 2014) on a top-down height map, with the
multi-object ranking of the table-cleaning experiment. Our own implementation, written from the
description in ``../shared/notes/table-cleaning.md`` (no public code copied).

For a parallel-jaw gripper at one opening width ``w`` and one angle ``theta`` of its opening axis
(angles in [0, pi): the jaw is point-symmetric):

- *contact region* ``H_t``: the rectangle between the finger inner faces, ``w`` along the opening
  axis by the finger width across it; the object should fill it;
- *collision region* ``H_c``: the two finger footprints just outside it; nothing may fill them.

With the fingertips at level ``d`` above the table, ``W_c = [h > d]`` (anything under a finger
collides) and ``W_t = [h > d + delta]`` (the object stands at least the insertion depth above the
tips). Both kernels are float masks normalised to sum 1, so the correlations are fractions:
``T = W_t (*) H_t`` the fill of the contact region, ``C = W_c (*) H_c`` the collision fraction.
(Public code uses 0/255 uint8 masks whose filters saturate, so T and C mean "any overlap"; we keep
fractions and explicit thresholds, ``fill_min`` and ``collision_max``.) ``G = blur([T >= fill_min]
and [C <= collision_max])`` rewards the centre of large collision-free areas; candidates are its
local maxima above ``score_min`` away from the border, then a non-maximum suppression.

Multi-object variant: each candidate counts the objects its contact region spans (a label map:
the segmentation render in simulation). Objects count only when each is cut across its short side
(its extent along the opening axis within the jaw band at most ``max_object_extent_m``) and all of
them fit the opening less a clearance; candidates rank by object count, then by score.
:func:`candidates_for_target` keeps those that contain a given object (``Grasp(target)``).

Map layout: ``height[i, j]`` is the height (m above the table) of the cell centred at
``x = x0 + (i + 0.5) res``, ``y = y0 + (j + 0.5) res`` (:class:`TopGrid`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from upp.validate import as_float_tuple, check_positive

NO_LABEL = -1
"""Label-map value of cells that show no object."""


@dataclass(frozen=True)
class TopGrid:
    """A top-down grid on the table plane: origin corner ``(x0_m, y0_m)``, square cells of
    ``res_m``, ``shape = (n_x, n_y)`` cells (rows along world x, columns along world y)."""

    x0_m: float
    y0_m: float
    res_m: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        check_positive(self, "res_m")
        nx, ny = (int(v) for v in self.shape)
        if nx < 1 or ny < 1:
            raise ValueError(f"TopGrid.shape must be two positive ints, got {self.shape!r}")
        object.__setattr__(self, "shape", (nx, ny))

    @classmethod
    def covering(cls, x_m: tuple[float, float], y_m: tuple[float, float], res_m: float) -> TopGrid:
        """The grid over the box ``x_m`` x ``y_m`` (m) at ``res_m`` per cell."""
        return cls(
            x_m[0],
            y_m[0],
            res_m,
            (math.ceil((x_m[1] - x_m[0]) / res_m), math.ceil((y_m[1] - y_m[0]) / res_m)),
        )

    def cell_xy(self, i: float | np.ndarray, j: float | np.ndarray) -> np.ndarray:
        """World xy (..., 2) of cell centres (i, j)."""
        return np.stack(
            [self.x0_m + (np.asarray(i) + 0.5) * self.res_m, self.y0_m + (np.asarray(j) + 0.5) * self.res_m],
            -1,
        )

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """Integer cell indices (..., 2) of world points (..., 2) (may lie outside the grid)."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.floor((xy - [self.x0_m, self.y0_m]) / self.res_m).astype(np.int64)


@dataclass(frozen=True)
class JawGeometry:
    """The parallel jaw as the evaluation sees it (defaults: the cleaning gripper of
    :mod:`upp.clean.env`, close to the RH-P12-RN: stroke 0-109 mm).

    ``finger_width_m`` across the opening axis, ``finger_thickness_m`` along it (finger and pad);
    ``tip_level_m`` the fingertips' height above the table during the grasp (``d``), and
    ``insertion_m`` how far the object must stand above them (``delta``)."""

    stroke_m: float = 0.109
    finger_width_m: float = 0.022
    finger_thickness_m: float = 0.012
    tip_level_m: float = 0.006
    insertion_m: float = 0.012

    def __post_init__(self) -> None:
        check_positive(self, "stroke_m", "finger_width_m", "finger_thickness_m", "insertion_m")
        if not (math.isfinite(self.tip_level_m) and self.tip_level_m >= 0):
            raise ValueError(f"JawGeometry.tip_level_m must be >= 0, got {self.tip_level_m!r}")


@dataclass(frozen=True)
class GraspabilityConfig:
    """Evaluation settings (lengths in m).

    - ``openings_m``: opening widths swept, each within the stroke; ``n_angles`` over [0, pi).
    - ``fill_min``: least fraction of the contact region above ``d + delta``; ``collision_max``:
      most fraction of the finger footprints above ``d`` (a little, for the masks' anti-aliased edges).
    - ``blur_sigma_m``: the Gaussian of G (public code: 25 px at about 1 mm/px, i.e. 25 mm; 20 mm here).
    - ``score_min``: least blurred score; ``nms_radius_m``: suppression radius; ``border_m``:
      candidates this close to the map border are dropped.
    - ``min_label_cells``: cells of an object inside the contact region for it to count;
      ``max_object_extent_m``: an object cut across its short side spans at most this along the
      opening axis; ``clearance_m``: the objects must fit the opening less this.
    - ``centre_on_objects``: move each candidate (with a label map) to the centre of the objects
      it spans, where that grasp is feasible and spans the same objects.
    """

    openings_m: tuple[float, ...] = (0.050, 0.080, 0.105)
    n_angles: int = 18
    fill_min: float = 0.15
    collision_max: float = 0.02
    blur_sigma_m: float = 0.02
    score_min: float = 0.2
    nms_radius_m: float = 0.025
    border_m: float = 0.015
    min_label_cells: int = 4
    max_object_extent_m: float = 0.042
    clearance_m: float = 0.006
    max_candidates: int = 20
    centre_on_objects: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "openings_m", tuple(float(w) for w in self.openings_m))
        if not self.openings_m or min(self.openings_m) <= 0:
            raise ValueError(
                f"GraspabilityConfig.openings_m must be positive widths, got {self.openings_m!r}"
            )
        check_positive(self, "n_angles", "blur_sigma_m", "nms_radius_m", "min_label_cells", "max_candidates")
        for name in ("fill_min", "collision_max", "score_min"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"GraspabilityConfig.{name} must be in [0, 1], got {v!r}")


@dataclass(frozen=True)
class GraspCandidate:
    """A top-down grasp: centre ``(x_m, y_m)``, opening-axis angle ``angle_rad`` in [0, pi),
    opening ``opening_m``; ``score`` the blurred graspability, ``fill`` the contact fill fraction;
    ``labels`` the objects its contact region spans (empty without a label map)."""

    x_m: float
    y_m: float
    angle_rad: float
    opening_m: float
    score: float
    fill: float
    labels: tuple[int, ...] = ()

    @property
    def n_objects(self) -> int:
        return len(self.labels)

    @property
    def yaw_rad(self) -> float:
        """Gripper yaw (its x axis) for this candidate: the opening axis is the gripper's y axis."""
        return self.angle_rad - math.pi / 2

    def as_dict(self) -> dict[str, float | list[int]]:
        return {
            "x_m": self.x_m,
            "y_m": self.y_m,
            "angle_rad": self.angle_rad,
            "opening_m": self.opening_m,
            "score": self.score,
            "fill": self.fill,
            "labels": list(self.labels),
        }


def _band_coords(half: int, res_m: float, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates (a along the opening axis, b across it) of kernel sub-samples (4x4 per cell)."""
    sub = (np.arange(4) + 0.5) / 4 - 0.5
    idx = np.arange(-half, half + 1)
    g = (idx[:, None] + sub[None, :]).reshape(-1) * res_m  # (K*4,)
    dx, dy = np.meshgrid(g, g, indexing="ij")
    a = dx * math.cos(angle) + dy * math.sin(angle)
    b = -dx * math.sin(angle) + dy * math.cos(angle)
    return a, b


def _pool(mask: np.ndarray, n: int) -> np.ndarray:
    """Average 4x4 sub-samples into cells: (n*4, n*4) -> (n, n)."""
    return mask.reshape(n, 4, n, 4).mean(axis=(1, 3))


def jaw_kernels(
    opening_m: float, angle_rad: float, jaw: JawGeometry, res_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(contact H_t, collision H_c) float32 kernels, each normalised to sum 1, centred on the grasp
    centre (odd side), for one opening and opening-axis angle."""
    reach = opening_m / 2 + jaw.finger_thickness_m
    half = math.ceil(math.hypot(reach, jaw.finger_width_m / 2) / res_m) + 1
    n = 2 * half + 1
    a, b = _band_coords(half, res_m, angle_rad)
    band = np.abs(b) <= jaw.finger_width_m / 2
    contact = _pool((band & (np.abs(a) <= opening_m / 2)).astype(np.float64), n)
    fingers = _pool((band & (np.abs(a) > opening_m / 2) & (np.abs(a) <= reach)).astype(np.float64), n)
    return (contact / contact.sum()).astype(np.float32), (fingers / fingers.sum()).astype(np.float32)


def _local_maxima(g: np.ndarray, score_min: float, border: int) -> np.ndarray:
    """(K, 2) cells where ``g`` is a 3x3 local maximum >= ``score_min`` away from the border."""
    peak = (g >= cv2.dilate(g, np.ones((3, 3), np.uint8))) & (g >= score_min)
    if border > 0:
        peak[:border], peak[-border:], peak[:, :border], peak[:, -border:] = False, False, False, False
    return np.argwhere(peak)


class GraspEvaluator:
    """Fast Graspability over a height map; the kernels are built once per (opening, angle)."""

    def __init__(
        self, grid: TopGrid, jaw: JawGeometry | None = None, config: GraspabilityConfig | None = None
    ):
        self.grid, self.jaw = grid, jaw or JawGeometry()
        self.config = cfg = config or GraspabilityConfig()
        too_wide = [w for w in cfg.openings_m if w > self.jaw.stroke_m]
        if too_wide:
            raise ValueError(f"openings {too_wide} m exceed the jaw's stroke of {self.jaw.stroke_m} m")
        self.angles = np.arange(cfg.n_angles) * math.pi / cfg.n_angles
        self.kernels = {
            (w, k): jaw_kernels(w, float(a), self.jaw, grid.res_m)
            for w in cfg.openings_m
            for k, a in enumerate(self.angles)
        }
        sigma = cfg.blur_sigma_m / grid.res_m
        self._blur = (2 * math.ceil(3 * sigma) + 1, sigma)

    def _check(self, height_m: np.ndarray, labels: np.ndarray | None) -> np.ndarray:
        h = np.asarray(height_m, dtype=np.float32)
        if h.shape != self.grid.shape:
            raise ValueError(f"height map must have the grid's shape {self.grid.shape}, got {h.shape}")
        if not np.all(np.isfinite(h)):
            raise ValueError("height map has non-finite cells; fill unknown cells before the evaluation")
        if labels is not None and np.shape(labels) != self.grid.shape:
            raise ValueError(
                f"label map must have the grid's shape {self.grid.shape}, got {np.shape(labels)}"
            )
        return h

    def score_maps(self, height_m: np.ndarray) -> dict[tuple[float, int], tuple[np.ndarray, np.ndarray]]:
        """Per (opening, angle index): (G blurred score, T fill fraction), each of the grid's shape."""
        h = self._check(height_m, None)
        jaw, cfg = self.jaw, self.config
        w_c = (h > jaw.tip_level_m).astype(np.float32)
        w_t = (h > jaw.tip_level_m + jaw.insertion_m).astype(np.float32)
        out = {}
        for key, (h_t, h_c) in self.kernels.items():
            t = cv2.filter2D(w_t, -1, h_t, borderType=cv2.BORDER_CONSTANT)
            c = cv2.filter2D(w_c, -1, h_c, borderType=cv2.BORDER_CONSTANT)
            feasible = ((t >= cfg.fill_min) & (c <= cfg.collision_max)).astype(np.float32)
            g = cv2.GaussianBlur(
                feasible, (self._blur[0],) * 2, self._blur[1], borderType=cv2.BORDER_CONSTANT
            )
            out[key] = (g, t)
        return out

    def evaluate(self, height_m: np.ndarray, labels: np.ndarray | None = None) -> list[GraspCandidate]:
        """Candidates best first: by objects spanned (with a label map), then by score, after NMS.
        With a label map and ``centre_on_objects``, each candidate moves to the centre of the
        objects it spans when the jaw there is feasible and spans the same objects."""
        cfg = self.config
        border = math.ceil(cfg.border_m / self.grid.res_m)
        h = self._check(height_m, labels)
        centres = _label_centres(labels, self.grid) if labels is not None else {}
        raw: list[GraspCandidate] = []
        for (w, k), (g, t) in self.score_maps(height_m).items():
            for i, j in _local_maxima(g, cfg.score_min, border):
                i, j = int(i), int(j)
                spanned: tuple[int, ...] = ()
                centred = False
                if labels is not None:
                    spanned = self.spanned_objects(labels, i, j, w, k)
                    if not spanned:  # infeasible, or no object at all (the parked gripper, say)
                        continue
                    if cfg.centre_on_objects:
                        i, j, k, centred = self._centred_cell(h, labels, centres, i, j, w, k, spanned, border)
                x, y = self.grid.cell_xy(i, j)
                cand = GraspCandidate(
                    float(x), float(y), float(self.angles[k]), w, float(g[i, j]), float(t[i, j]), spanned
                )
                raw.append((centred, cand))
        # More objects first; then a grasp centred on its objects before one off their centre.
        raw.sort(key=lambda e: (-e[1].n_objects, not e[0], -e[1].score, -e[1].fill))
        return self._nms([c for _, c in raw])

    def _centred_cell(
        self,
        height_m: np.ndarray,
        labels: np.ndarray,
        centres: dict[int, np.ndarray],
        i: int,
        j: int,
        opening_m: float,
        k: int,
        spanned: tuple[int, ...],
        border: int,
    ) -> tuple[int, int, int, bool]:
        """``(i, j, k, True)`` with the cell (and angle index: this one or a neighbour) of the
        grasp centred on ``spanned`` (the midpoint of their centres' extents along and across the
        opening axis) when the jaw there is feasible and spans the same objects (or the candidate
        already is there, within a cell); else the candidate's own ``(i, j, k, False)``. G is flat
        over a wide feasible area, so its maxima fall anywhere on it, often near the objects' ends,
        where a grasp of two staggered blocks lets one turn out of the jaw (docs/cleaning.md)."""
        n_i, n_j = self.grid.shape
        here = self.grid.cell_xy(i, j)
        n = len(self.angles)
        for kk in (k, (k - 1) % n, (k + 1) % n):
            angle = float(self.angles[kk])
            axes = np.array([[math.cos(angle), math.sin(angle)], [-math.sin(angle), math.cos(angle)]])
            proj = np.array([axes @ (centres[v] - here) for v in spanned])  # (n, 2): along a, along b
            target = here + ((proj.min(axis=0) + proj.max(axis=0)) / 2) @ axes
            ci, cj = (int(v) for v in self.grid.cell_of(target))
            if kk == k and max(abs(ci - i), abs(cj - j)) <= 1:
                return i, j, k, True
            if (
                border <= ci < n_i - border
                and border <= cj < n_j - border
                and self._feasible_at(height_m, ci, cj, opening_m, kk)
                and self.spanned_objects(labels, ci, cj, opening_m, kk) == spanned
            ):
                return ci, cj, kk, True
        return i, j, k, False

    def _feasible_at(self, height_m: np.ndarray, i: int, j: int, opening_m: float, k: int) -> bool:
        """The fill and collision tests of :meth:`score_maps` at one cell."""
        jaw, cfg = self.jaw, self.config
        h_t, h_c = self.kernels[(opening_m, k)]
        half = h_t.shape[0] // 2
        window = np.pad(height_m, half)[i : i + 2 * half + 1, j : j + 2 * half + 1]
        fill = float(((window > jaw.tip_level_m + jaw.insertion_m) * h_t).sum())
        collision = float(((window > jaw.tip_level_m) * h_c).sum())
        return fill >= cfg.fill_min and collision <= cfg.collision_max

    def spanned_objects(
        self, labels: np.ndarray, i: int, j: int, opening_m: float, k: int
    ) -> tuple[int, ...] | None:
        """Objects the contact region at cell (i, j) spans, or None when the multi-object grasp is
        infeasible (an object not cut across its short side, or the objects wider than the opening
        less the clearance)."""
        cfg = self.config
        h_t = self.kernels[(opening_m, k)][0]
        half = h_t.shape[0] // 2
        lab = np.asarray(labels)
        padded = np.pad(lab, half, constant_values=NO_LABEL)
        window = padded[i : i + 2 * half + 1, j : j + 2 * half + 1]
        inside = h_t > 0.5 * h_t.max()
        ids, counts = np.unique(window[inside & (window != NO_LABEL)], return_counts=True)
        kept = [int(v) for v, c in zip(ids, counts, strict=True) if c >= cfg.min_label_cells]
        if not kept:
            return ()
        res, angle = self.grid.res_m, float(self.angles[k])
        di, dj = np.meshgrid(np.arange(-half, half + 1), np.arange(-half, half + 1), indexing="ij")
        a = (di * math.cos(angle) + dj * math.sin(angle)) * res
        b = (-di * math.sin(angle) + dj * math.cos(angle)) * res
        band = np.abs(b) <= self.jaw.finger_width_m / 2
        lo, hi = math.inf, -math.inf
        for v in kept:
            along = a[band & (window == v)]
            extent = float(along.max() - along.min()) + res
            if extent > cfg.max_object_extent_m:
                return None
            lo, hi = min(lo, float(along.min())), max(hi, float(along.max()))
        if len(kept) > 1 and (hi - lo + res) > opening_m - cfg.clearance_m:
            return None
        return tuple(kept)

    def _nms(self, ranked: list[GraspCandidate]) -> list[GraspCandidate]:
        cfg = self.config
        kept: list[GraspCandidate] = []
        for c in ranked:
            if all(math.hypot(c.x_m - o.x_m, c.y_m - o.y_m) >= cfg.nms_radius_m for o in kept):
                kept.append(c)
                if len(kept) >= cfg.max_candidates:
                    break
        return kept


def _label_centres(labels: np.ndarray, grid: TopGrid) -> dict[int, np.ndarray]:
    """Each object's footprint centre (x, y) in m, from the label map."""
    lab = np.asarray(labels)
    out = {}
    for v in np.unique(lab[lab != NO_LABEL]):
        ii, jj = np.nonzero(lab == v)
        out[int(v)] = grid.cell_xy(ii.mean(), jj.mean())
    return out


def candidates_for_target(candidates: list[GraspCandidate], target: int) -> list[GraspCandidate]:
    """``Grasp(target)``: the candidates whose contact region contains object ``target``, best first."""
    return [c for c in candidates if target in c.labels]


def block_height_map(
    grid: TopGrid, boxes: list[tuple[float, float, float, float, float, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """(height (n_x, n_y) float32 m, labels (n_x, n_y) int16) of cuboids on a flat table, each
    ``(x_m, y_m, theta_rad, length_m, width_m, height_m)``; label k for box k. For synthetic maps
    (tests, benchmarks) and as the exact oracle of the rendered map."""
    ii, jj = np.meshgrid(np.arange(grid.shape[0]), np.arange(grid.shape[1]), indexing="ij")
    xy = grid.cell_xy(ii, jj)
    height = np.zeros(grid.shape, np.float32)
    labels = np.full(grid.shape, NO_LABEL, np.int16)
    for k, box in enumerate(boxes):
        x, y, th, ln, wd, ht = as_float_tuple("box", box, 6)
        d = xy - [x, y]
        along = d[..., 0] * math.cos(th) + d[..., 1] * math.sin(th)
        across = -d[..., 0] * math.sin(th) + d[..., 1] * math.cos(th)
        inside = (np.abs(along) <= ln / 2) & (np.abs(across) <= wd / 2) & (ht > height)
        height[inside] = ht
        labels[inside] = k
    return height, labels
