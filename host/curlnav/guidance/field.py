"""The curl guidance field G = T + H + S of the paper (section II), over a scan's hits.

One `CurlGuidance.step` per control cycle turns the robot's state, the target and the world-frame
hits into the field, its direction, the direction factors D and the sparse/dense mode. The
formulas and every choice the paper leaves open are written out in docs/algorithm.md.

At a LIDAR's few hundred hits the cost of a step is the number of calls it makes, not the
arithmetic: the loops over the hits (where each is, in front or behind, along and across the
line to the target, the mode switch, the D factors and weights) are compiled
(guidance/kernels.py); the exponentials and the weighted sum are numpy's, as a vectorised
exp and one BLAS dot product of the hits as complex numbers z = x + iy. (A hit within rounding
of the target line or of abeam may count for either side, as it may in any other order of the
same arithmetic.)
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

_NO_HITS = np.empty((0, 2), dtype=np.float64)
_NO_HITS.setflags(write=False)
# Up to this many hits the weighted sum is one BLAS dot product (zdotu), several times cheaper
# than a ufunc product and sum. OpenBLAS (0.3.31 in the numpy 2.4 wheels) runs its level-1 dot
# in the calling thread below 10 000 elements and splits it over threads above: on a busy
# two-core robot computer that wake-up turns microseconds into milliseconds, so larger counts
# keep the ufunc sum.
# Measured: process CPU time equals wall time for np.dot of two complex vectors up to 8192
# elements, and is about twice the wall time from 16 384 on.
_DOT_MAX = 8192
_ROW_STRIDES = (16, 8)  # of a C-contiguous (N, 2) float64 array
# Below this share of the total, the weighted vote for the first dense sign counts as a tie.
_TIE = 1e-9
_NDARRAY = np.ndarray
_FLOAT = np.dtype(np.float64)

# The functions of the hot path, looked up once.
_look, _decide = kernels.look, kernels.decide
_multiply, _exp, _sum, _dot = np.multiply, np.exp, np.add.reduce, np.dot
_hypot, _cos, _sin, _atan2, _isfinite = math.hypot, math.cos, math.sin, math.atan2, math.isfinite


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
        self._work = _Work(1024)  # grown when a step has more hits
        kernels.ensure_ready()  # compiled (or loaded) now, not in the first cycle
        self.reset()

    @property
    def config(self) -> GuidanceConfig:
        return self._config

    @config.setter
    def config(self, config: GuidanceConfig) -> None:
        # The constants a step needs, read once: at a few hundred hits a step lasts some ten
        # microseconds, and each property lookup is a visible part of that.
        self._config = config
        self._constants = (
            config.t0,
            config.h0,
            config.s0,
            config.standstill_speed,
            config.pass_width_effective,
            config.exit_width,
            -1.0 / config.sigma2_effective,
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
        """
        try:  # the usual case in one go; anything unusual is looked at input by input
            x0, y0 = position
            vx, vy = velocity
            xt, yt = target
            x0, y0, theta0 = float(x0), float(y0), float(heading)
            vx, vy, xt, yt = float(vx), float(vy), float(xt), float(yt)
            usual = (
                _isfinite(x0)
                and _isfinite(y0)
                and _isfinite(theta0)
                and _isfinite(vx)
                and _isfinite(vy)
                and _isfinite(xt)
                and _isfinite(yt)
            )
        except (TypeError, ValueError):
            usual = False
        if not usual:
            x0, y0 = _vector(position, "position")
            theta0 = _scalar(heading, "heading")
            vx, vy = _vector(velocity, "velocity")
            xt, yt = _vector(target, "target")
        # NaN and inf in the hits are looked for below, from the squared distances a step needs
        # anyway, before any arithmetic that such a hit would make numpy warn about.
        hard = hard_hits
        if not (
            type(hard) is _NDARRAY and hard.dtype is _FLOAT and hard.strides == _ROW_STRIDES and hard.shape[1] == 2
        ):  # anything but the usual contiguous (N, 2) floats
            hard = _hits(hard_hits, "hard_hits", check=False)
        if soft_hits is None:
            soft = _NO_HITS
        else:
            try:
                soft = _hits(soft_hits, "soft_hits", check=False)
            except Exception:
                _refuse_non_finite(hard, "hard_hits")  # the error of the earlier input first
                raise
        n, m = len(hard), len(soft)
        t0, h0, s0, standstill, pass_width, exit_width, k_fall = self._constants

        # T = T0 (r_T - r_0) / |r_T - r_0|: constant norm; zero on the target itself.
        ux, uy = xt - x0, yt - y0
        distance = _hypot(ux, uy)
        cos0, sin0 = _cos(theta0), _sin(theta0)
        if distance > 0.0:
            tx, ty = ux / distance, uy / distance
            gx, gy = t0 * tx, t0 * ty
        else:
            tx, ty = cos0, sin0  # the line to the target degenerates: look along the heading
            gx = gy = 0.0
        # "Behind" is judged against the velocity, or the heading when standing still.
        if _hypot(vx, vy) < standstill:
            mx, my = cos0, sin0
        else:
            mx, my = vx, vy

        mode = previous = self.mode
        if n + m == 0:
            d_hard = np.empty(0)
            d_soft = np.empty(0)
            if mode == DENSE:  # no hits: the line is open
                mode = self.mode = SPARSE
                self.dense_sign = 0.0
        else:
            pts = hard if m == 0 else (soft if n == 0 else np.concatenate((hard, soft)))
            count = n + m
            work = self._work
            if work.capacity < count:
                work = self._work = _Work(max(count, 2 * work.capacity))
            d_xy, exponent, along, side, ahead, weight_xy = work.buffers
            finite, i_left, i_right = _look(pts, x0, y0, tx, ty, mx, my, k_fall, d_xy, exponent, along, side, ahead)
            if not finite:
                _refuse_non_finite(hard, "hard_hits")
                _refuse_non_finite(soft, "soft_hits")
                _refuse_huge(hard, soft, (x0, y0, xt, yt))  # finite, but squares overflow
            fade = exponent[:count]
            _exp(fade, fade)  # exp(-|r_i - r_0|^2 / sigma^2)
            d_all = np.empty(count)
            dense, sign, k = _decide(
                d_xy, fade, along, side, ahead, n, i_left, i_right, distance / 2.0, mode == SPARSE,
                pass_width, exit_width, self.dense_sign, h0, s0, _TIE, tx, ty, mx, my, d_all, weight_xy,
            )  # fmt: skip
            if dense != (mode == DENSE):
                mode = self.mode = DENSE if dense else SPARSE
            self.dense_sign = sign
            # H + S = sum_i k_i D_i (y_i - y0, -(x_i - x0)) exp(-|r_i - r_0|^2 / sigma^2)
            #       = -i sum_i k_i D_i d_i exp(-|r_i - r_0|^2 / sigma^2)
            # with the hits as complex numbers d_i = (x_i - x0) + i (y_i - y0) and the weights
            # in the real parts of a complex array (its imaginary parts stay zero).
            d, weight = work.d[:count], work.weight[:count]
            if count <= _DOT_MAX:  # a single-threaded BLAS dot (see _DOT_MAX)
                weighted = _dot(d, weight).item()
            else:
                weighted = _sum(_multiply(d, weight)).item()
            gx += k * weighted.imag
            gy -= k * weighted.real
            if m:
                d_hard, d_soft = d_all[:n], d_all[n:]
            else:
                d_hard, d_soft = d_all, np.empty(0)
        if not (_isfinite(gx) and _isfinite(gy)):
            # Finite coordinates so large that the field overflows (NaN and inf were refused
            # above); the mode they gave is kept, as the step has looked at them.
            _refuse_huge(hard, soft, (x0, y0, xt, yt))

        if gx == 0.0 and gy == 0.0:
            theta_target = wrap_angle(theta0)  # no preference: keep going as it points
        else:
            theta_target = _atan2(gy, gx)
        return GuidanceResult(np.array((gx, gy)), theta_target, mode, d_hard, d_soft, mode != previous)


class _Work:
    """Work arrays for up to `capacity` hits, made once and reused from step to step (a step
    uses the first of each), so a step allocates little."""

    def __init__(self, capacity: int):
        self.capacity = capacity
        self.d = np.empty(capacity, dtype=np.complex128)  # the hits from the robot, as complex numbers
        self.weight = np.zeros(capacity, dtype=np.complex128)  # the imaginary parts stay zero
        self.buffers = (
            self.d.view(np.float64).reshape(capacity, 2),
            np.empty(capacity),  # -|d|^2 / sigma^2, then exp of it
            np.empty(capacity),  # along the line to the target
            np.empty(capacity),  # across it
            np.empty(capacity, dtype=bool),  # in front of the motion
            self.weight.view(np.float64).reshape(capacity, 2),
        )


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
    """value as a C-contiguous (N, 2) float64 array; NaN and inf refused unless not `check`."""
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
