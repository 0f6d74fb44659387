"""The curl guidance field G = T + H + S of the paper (section II), over a scan's hits.

One `CurlGuidance.step` per control cycle turns the robot's state, the target and the world-frame
hits into the field, its direction, the direction factors D and the sparse/dense mode. The
formulas and every choice the paper leaves open are written out in docs/algorithm.md.

At a LIDAR's few hundred hits the cost of a step is the number of calls it makes, not the
arithmetic, and more so when the rest of the control cycle has evicted the caches: the usual
step (float64 arrays in) is one compiled call (guidance/kernels.py's `step`), from the inputs to
the field, its direction, the mode and the D factors. Its exponentials are the C library's exp,
its weighted sum a plain loop over the hits in order (hard, then soft). Any other input is
checked and converted here first, and refused with an error naming it when it is malformed.
(A hit within rounding of the target line or of abeam may count for either side, as it may in
any other order of the same arithmetic.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from curlnav.geometry import wrap_angle
from curlnav.guidance import kernels
from curlnav.guidance.config import GuidanceConfig

SPARSE = "sparse"
DENSE = "dense"

# No hits, for the step's kernel (writable: a read-only array is another type to it).
_NO_HITS = np.empty((0, 2), dtype=np.float64)
_ROW_STRIDES = (16, 8)  # of a C-contiguous (N, 2) float64 array
# Below this share of the total, the weighted vote for the first dense sign counts as a tie.
_TIE = 1e-9
_FLOAT = np.dtype(np.float64)
_NDARRAY = np.ndarray

_step, _step_at = kernels.step, kernels.step_at  # looked up once: the hot path
_UNUSUAL, _OVERFLOW = kernels.UNUSUAL, kernels.OVERFLOW  # (kernels.OK is 0)
_OTHER_TYPES = -1  # the usual path's kernel refused the inputs' types
_isfinite = math.isfinite


@dataclass(slots=True)
class GuidanceResult:
    """What one guidance step decided, in the world frame."""

    field: np.ndarray  # G = T + H + S at the robot, shape (2,)
    theta_target: float  # atan2(G_y, G_x), rad; the heading itself (wrapped) when G is zero
    mode: str  # "sparse" or "dense"
    d_hard: np.ndarray  # D factor of each hard hit, shape (N,), values in {-1, 0, 1}
    d_soft: np.ndarray  # D factor of each soft hit, shape (M,)
    mode_switched: bool  # the mode changed in this step


class CurlGuidance:
    """The guidance of one robot: the field plus the state held between steps.

    `mode` ("sparse" or "dense") and `dense_sign` (the held rotation, +1.0 or -1.0 while dense,
    0.0 otherwise) are that state, to be read; a planner that chooses the way round itself says
    so with `hold_rotation`.
    """

    def __init__(self, config: GuidanceConfig | None = None):
        if config is None:
            config = GuidanceConfig()
        if not isinstance(config, GuidanceConfig):
            raise TypeError(f"config must be a GuidanceConfig, got {type(config).__name__}")
        self.config = config
        kernels.ensure_ready()  # compiled (or loaded) now, not in the first cycle
        self._usual_types = True  # the caller's arrays are of the types the kernel takes
        self.reset()

    @property
    def config(self) -> GuidanceConfig:
        return self._config

    @config.setter
    def config(self, config: GuidanceConfig) -> None:
        # The constants a step needs, read once, as the kernel takes them (kernels.PARAMS).
        self._config = config
        self._params = np.array(
            [
                config.t0,
                config.h0,
                config.s0,
                config.standstill_speed,
                config.pass_width_effective,
                config.exit_width,
                -1.0 / config.sigma2_effective,
                _TIE,
            ]
        )

    def reset(self) -> None:
        """Forget the mode and the dense rotation sign (a new run)."""
        self.mode = SPARSE
        self.dense_sign = 0.0

    def hold_rotation(self, sign: float) -> None:
        """Hold the rotation `sign` (+1 counter-clockwise, -1 clockwise) for the rest of this
        dense spell, in place of the one the guidance chose on entering it; the next switch to
        sparse forgets it as usual. Only while dense: in sparse mode D follows the side."""
        if self.mode != DENSE:
            raise ValueError("hold_rotation: the guidance is not in dense mode")
        if sign not in (1.0, -1.0):
            raise ValueError(f"hold_rotation: the sign must be +1 or -1, got {sign!r}")
        self.dense_sign = float(sign)

    def step(self, position, heading, velocity, target, hard_hits, soft_hits=None) -> GuidanceResult:
        """One guidance cycle.

        position, velocity, target: (2,) world frame (m, m/s, m); heading: rad;
        hard_hits (N, 2), soft_hits (M, 2): world-frame hits, numpy arrays or sequences.
        Raises ValueError naming the input when one is malformed, NaN or infinite.

        T points at the target with constant norm T0; each hit in front of the motion adds
        k D exp(-|r_i - r_0|^2 / sigma^2) (y_i - y0, -(x_i - x0)), with D from the side of the
        target line it is on (sparse) or the held rotation (dense); the mode switches on the
        width of the passage the target line crosses (docs/algorithm.md, sections 1 to 3).
        """
        previous = self.mode
        soft = _NO_HITS if soft_hits is None else soft_hits
        status = _UNUSUAL
        if (
            self._usual_types
            and type(hard_hits) is _NDARRAY
            and type(soft) is _NDARRAY
            and type(position) is _NDARRAY
            and type(velocity) is _NDARRAY
            and type(target) is _NDARRAY
        ):  # the usual inputs, arrays, in one call; the kernel checks shapes and values
            try:
                status, dense, sign, field, theta, d_hard, d_soft = _step(
                    hard_hits, soft, position, velocity, target, heading, previous == SPARSE, self.dense_sign,
                    self._params,
                )  # fmt: skip
            except (TypeError, ValueError):  # not float64, C-contiguous and writable (see below)
                status = _OTHER_TYPES
        if status:  # not OK: anything unusual is looked at input by input
            other_types = status == _OTHER_TYPES
            status, dense, sign, field, theta, d_hard, d_soft = self._checked_step(
                position, heading, velocity, target, hard_hits, soft_hits, previous == SPARSE
            )
            if other_types:
                # The kernel is compiled for float64, C-contiguous, writable arrays only, and
                # finding out that these are not is slow: since they made a good step, this
                # caller's inputs go straight to the checked path from now on (the same result).
                self._usual_types = False
        mode = self.mode = DENSE if dense else SPARSE
        self.dense_sign = sign
        if theta != theta:  # a zero field (the kernel's NaN): no preference, keep going as it points
            theta = wrap_angle(float(heading))
        return GuidanceResult(field, theta, mode, d_hard, d_soft, mode != previous)

    def _checked_step(self, position, heading, velocity, target, hard_hits, soft_hits, sparse: bool):
        """The step's kernel on inputs looked at one by one and converted: raises ValueError
        naming the first malformed, NaN or infinite input (in the order of the arguments), or
        saying that finite coordinates overflow the field; else returns the kernel's result."""
        x0, y0 = _vector(position, "position")
        theta0 = _scalar(heading, "heading")
        vx, vy = _vector(velocity, "velocity")
        xt, yt = _vector(target, "target")
        hard = _hits(hard_hits, "hard_hits", check=False)
        if soft_hits is None:
            soft = _NO_HITS
        else:
            try:
                soft = _hits(soft_hits, "soft_hits", check=False)
            except Exception:
                _refuse_non_finite(hard, "hard_hits")  # the error of the earlier input first
                raise
        out = _step_at(hard, soft, x0, y0, theta0, vx, vy, xt, yt, sparse, float(self.dense_sign), self._params)
        status = out[0]
        if status == _UNUSUAL:  # a hit not finite, or finite but its square overflows
            _refuse_non_finite(hard, "hard_hits")
            _refuse_non_finite(soft, "soft_hits")
            _refuse_huge(hard, soft, (x0, y0, xt, yt))
        elif status == _OVERFLOW:
            # Finite coordinates so large that the field overflows; the mode they gave is kept,
            # as the step has looked at them.
            self.mode = DENSE if out[1] else SPARSE
            self.dense_sign = out[2]
            _refuse_huge(hard, soft, (x0, y0, xt, yt))
        return out


def field_at(points, target, hard_hits, soft_hits, d_hard, d_soft, config=None) -> np.ndarray:
    """The field G at many positions (K, 2) for given D factors: the picture of one step.

    The D factors belong to the hits (as a step decided them), not to the positions, so this is
    the field the robot would feel anywhere if the decision were held.
    """
    cfg = GuidanceConfig() if config is None else config
    p = _hits(points, "points")
    xt, yt = _vector(target, "target")
    hard = _hits(hard_hits, "hard_hits")
    soft = _NO_HITS if soft_hits is None else _hits(soft_hits, "soft_hits")
    dh = _factors(d_hard, hard.shape[0], "d_hard")
    ds = _factors(d_soft, soft.shape[0], "d_soft") if soft_hits is not None else _NO_HITS[:, 0]
    hits = np.concatenate((hard, soft))
    k = np.concatenate((cfg.h0 * dh, cfg.s0 * ds))

    ux = xt - p[:, 0]
    uy = yt - p[:, 1]
    norm = np.hypot(ux, uy)
    on_target = norm == 0.0
    norm[on_target] = 1.0
    out = np.column_stack((cfg.t0 * ux / norm, cfg.t0 * uy / norm))
    out[on_target] = 0.0
    if hits.shape[0] == 0:
        return out
    neg_inv_sigma2 = -1.0 / cfg.sigma2_effective
    rows = max(1, 1_000_000 // hits.shape[0])  # bound the (rows, N) temporaries
    for start in range(0, p.shape[0], rows):
        block = p[start : start + rows]
        dx = hits[None, :, 0] - block[:, 0, None]
        dy = hits[None, :, 1] - block[:, 1, None]
        w = np.exp((dx * dx + dy * dy) * neg_inv_sigma2) * k
        out[start : start + rows, 0] += np.sum(w * dy, axis=1)
        out[start : start + rows, 1] -= np.sum(w * dx, axis=1)
    return out


def _scalar(value, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not _isfinite(number):
        raise ValueError(f"{name} must be finite, got {number}")
    return number


def _vector(value, name: str) -> tuple[float, float]:
    try:
        x, y = value  # a 2-vector; a (2, k) array fails in float() below
        x, y = float(x), float(y)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 2-vector (x, y) of numbers, got {value!r}") from None
    if not (_isfinite(x) and _isfinite(y)):
        raise ValueError(f"{name} must be finite, got ({x}, {y})")
    return x, y


def _hits(value, name: str, check: bool = True) -> np.ndarray:
    """value as a C-contiguous, writable (N, 2) float64 array (the type the step's kernel is
    compiled for); NaN and inf refused if `check`."""
    if type(value) is np.ndarray and value.dtype is _FLOAT:
        a = value  # the usual case, without a conversion call
    else:
        try:
            a = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be an (N, 2) array of numbers") from None
    if a.ndim != 2 or a.shape[1] != 2:
        if a.size == 0:
            return _NO_HITS
        raise ValueError(f"{name} must have shape (N, 2), got shape {a.shape}")
    if a.strides != _ROW_STRIDES and not a.flags.c_contiguous:  # (16, 8): contiguous rows
        a = np.ascontiguousarray(a)
    if not a.flags.writeable:
        a = a.copy()
    if check:
        _refuse_non_finite(a, name)
    return a


def _refuse_non_finite(a: np.ndarray, name: str) -> None:
    """Raise ValueError naming the first hit of `a` with a NaN or infinite coordinate."""
    bad = np.flatnonzero(~np.isfinite(a).all(axis=1))  # isfinite itself never warns
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{name}[{i}] = ({a[i, 0]}, {a[i, 1]}) is not finite")


def _refuse_huge(hard: np.ndarray, soft: np.ndarray, points: tuple[float, ...]) -> None:
    """Finite coordinates so large that the field overflows: a frame or units mistake."""
    biggest = max(float(np.abs(a).max(initial=0.0)) for a in (hard, soft, np.array(points)))
    raise ValueError(f"coordinates up to {biggest:g} m overflow the field; check units and frame")


def _factors(value, count: int, name: str) -> np.ndarray:
    try:
        d = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of -1, 0 or 1") from None
    if d.shape[0] != count:
        raise ValueError(f"{name} has {d.shape[0]} factors for {count} hits")
    if not np.isin(d, (-1.0, 0.0, 1.0)).all():
        raise ValueError(f"{name} must hold only -1, 0 or 1")
    return d
