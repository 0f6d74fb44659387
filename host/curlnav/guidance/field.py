"""The curl guidance field G = T + H + S of the paper (section II), vectorized over the hits.

One `CurlGuidance.step` per control cycle turns the robot's state, the target and the world-frame
hits into the field, its direction, the direction factors D and the sparse/dense mode. The
formulas and every choice the paper leaves open are written out in docs/algorithm.md.

The hits are handled as complex numbers z = x + iy (a zero-copy view of the (N, 2) array), which
packs the paper's 2-D vector arithmetic into few numpy calls: at a LIDAR's few hundred hits the
cost of a step is the number of calls, not the arithmetic. (numpy's complex products may fuse a
multiply and an add, so a hit within rounding of the target line or of abeam may count for either
side, as it may in any other order of the same arithmetic.)
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from curlnav.geometry import wrap_angle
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
_COMPLEX = np.dtype(np.complex128)
_NDARRAY = np.ndarray
_FLOAT = np.dtype(np.float64)
_ZERO = np.zeros(())  # a ready-made operand is cheaper than a Python 0.0 in a ufunc call
_ZERO.setflags(write=False)
_INF = math.inf
_PACK = struct.Struct("7d").pack_into  # the step's constants into the work operands

# The functions of the hot path, looked up once.
_subtract, _multiply, _negative = np.subtract, np.multiply, np.negative
_square, _exp, _greater, _copysign = np.square, np.exp, np.greater, np.copysign
_add, _sum, _dot = np.add, np.add.reduce, np.dot
_hypot, _cos, _sin, _atan2, _isfinite = math.hypot, math.cos, math.sin, math.atan2, math.isfinite
_copysign1 = math.copysign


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
        self._work = _Work(0)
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
            work = self._work
            if work.count != n + m:
                work = self._work = _Work(n + m)
            (
                pack,
                constants,
                z0,
                t_conj,
                m_conj,
                fall,
                d,
                d_column,
                d_xy,
                squares,
                squares_xy,
                square_x,
                square_y,
                lateral,
                fade,
                ahead,
                side,
                nearest_left,
                nearest_right,
                weight,
                weight_re,
                product,
                dot,
                total,
            ) = work.views
            # The step's constants go into the 0-d operands in one write: a ready-made operand
            # is cheaper for a ufunc than a Python number.
            pack(constants, 0, x0, y0, tx, -ty, mx, -my, k_fall)
            # The hits as complex numbers z_i = x_i + i y_i (a view of the (N, 2) array):
            # d_i = z_i - z0, the hit seen from the robot.
            z = pts.view(_COMPLEX)
            _subtract(z, z0, d_column)
            _square(d_xy, squares_xy)
            _add(square_x, square_y, fade)  # |r_i - r_0|^2
            # A NaN or infinite coordinate makes its squared distance NaN or inf, and the
            # search for the largest finds the first NaN or else an inf; nothing so far
            # has warned.
            if not fade.item(fade.argmax()) < _INF:
                _refuse_non_finite(hard, "hard_hits")
                _refuse_non_finite(soft, "soft_hits")
                _refuse_huge(hard, soft, (x0, y0, xt, yt))  # finite, but squares overflow
            _multiply(fade, fall, fade)
            _exp(fade, fade)  # exp(-|r_i - r_0|^2 / sigma^2)
            # In front of the motion: v . (r_i - r_0) = Re(d conj(v)) > 0.
            _multiply(d, m_conj, product)
            _greater(dot, _ZERO, ahead)
            # d conj(t) = along + i side: the hit along the robot-to-target line and across
            # it (left positive); the sides are copied out contiguous for the searches.
            _multiply(d, t_conj, squares)
            side[:] = lateral  # (a slice copy: cheaper than a ufunc)
            hit = d.item

            # The mode switch (see _gap). The hits nearest the line on each side: the smallest
            # side >= +0 and the negative one closest to zero. Read as unsigned integers the
            # non-negative doubles come first, in order of size; read as signed ones the
            # negative doubles come first, -0 lowest and then in order of size. Usually these
            # two lie between robot and target, and then they are the references of the
            # passage; if not, the band of candidates is searched.
            width = pass_width if mode == SPARSE else exit_width
            i_left, i_right = nearest_left(), nearest_right()
            left, right = side.item(i_left), side.item(i_right)
            if not (_copysign1(1.0, left) > 0.0 and left <= width and _copysign1(1.0, right) < 0.0 and right >= -width):
                gap = _INF  # no hit at all on one side within the width: the line is open
            else:
                half = distance / 2.0
                ref_left, ref_right = hit(i_left), hit(i_right)
                if not (
                    abs(tx * ref_left.real + ty * ref_left.imag - half) <= half
                    and abs(tx * ref_right.real + ty * ref_right.imag - half) <= half
                ):
                    gap = self._gap(work, half, width)  # a nearest hit is beyond an end
                else:
                    gap = abs(ref_left - ref_right)  # above the gap
                    if gap >= width:
                        gap = left - right  # below it
                        if gap <= width:
                            gap = self._gap(work, half, width)
            if mode == SPARSE:
                if gap < pass_width:
                    mode = self.mode = DENSE
                    self.dense_sign = self._first_dense_sign(work, n, tx, ty, mx, my)
            elif gap > exit_width:
                mode = self.mode = SPARSE
                self.dense_sign = 0.0

            # D: +1 left of the line, -1 right, 0 behind; the held sign when dense. A cast of
            # the booleans is much cheaper than arithmetic on them.
            sign = self.dense_sign
            d_all = ahead.astype(_FLOAT)
            if mode == SPARSE:
                _copysign(d_all, side, d_all)
            elif sign == -1.0 and type(sign) is float:
                _negative(d_all, d_all)
            elif not (sign == 1.0 and type(sign) is float):
                _multiply(d_all, sign, d_all)

            # H + S = sum_i k_i D_i (y_i - y0, -(x_i - x0)) exp(-|r_i - r_0|^2 / sigma^2)
            #       = -i sum_i k_i D_i d_i exp(-|r_i - r_0|^2 / sigma^2)
            # The weights go into the real part of a complex array whose imaginary part
            # stays zero: a complex times real product would convert the reals chunk by
            # chunk first.
            w = _multiply(d_all, fade, weight_re)
            if m and n and h0 != s0:
                w[:n] *= h0
                w[n:] *= s0
                k = 1.0
            else:
                k = h0 if m == 0 else s0
            if n + m <= _DOT_MAX:  # a single-threaded BLAS dot (see _DOT_MAX)
                weighted = _dot(d, weight).item()
            else:
                _sum(_multiply(d, weight, product), 0, out=total)
                weighted = total.item()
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

    def _gap(self, work: _Work, half: float, width: float) -> float:
        """Width of the passage the robot-to-target line crosses, m; inf when nothing straddles it.

        Candidates lie between the robot and the target (|along - half| <= half) and within
        the current switching width of the line: a pair that straddles the line closer than
        that width cannot have a member farther out. The candidate nearest the line on each
        side is a reference, and the gap is the smallest distance from a reference to a
        candidate on the other side. It lies between the references' lateral spacing and their
        distance, so when those two bounds already settle the comparison with the width, the
        bound is returned.
        """
        side = work.side
        d, along = work.d, work.along
        # The references first, among the hits between robot and target: the others get the
        # side +inf, which neither search prefers to any candidate.
        offset = _subtract(along, half, work.key)
        np.abs(offset, offset)
        key = np.where(offset <= half, side, _INF)
        i_left, i_right = key.view(np.uint64).argmin(), key.view(np.int64).argmin()
        left, right = key.item(i_left), key.item(i_right)
        if not (_copysign1(1.0, left) > 0.0 and left <= width and _copysign1(1.0, right) < 0.0 and right >= -width):
            return math.inf  # no candidate on one side: the line is open
        ref_left, ref_right = d.item(i_left), d.item(i_right)
        upper = abs(ref_left - ref_right)
        if upper < width:
            return upper
        lower = left - right
        if lower > width:
            return lower
        inside = (offset <= half) & (np.abs(side) <= width)
        lateral, hits = side[inside], d[inside]
        right_side = np.signbit(lateral)
        to_right = float(np.abs(hits[right_side] - ref_left).min())
        to_left = float(np.abs(hits[~right_side] - ref_right).min())
        return min(to_right, to_left)

    def _first_dense_sign(self, work: _Work, n: int, tx, ty, mx, my) -> float:
        """The rotation dense mode starts with: the one most of the field already has.

        Each obstacle in front votes with its sparse sign, weighted by the strength of its
        field k_i |r_i - r_0| exp(-|r_i - r_0|^2 / sigma^2); so entering dense mode flips the
        least field. A tie follows the motion: moving to the left of the target line keeps
        obstacles on the right (D = -1); otherwise D = +1 (counter-clockwise, as in the paper's
        Figure 7).
        """
        cfg = self._config
        strength = np.abs(work.d) * work.fade
        strength *= work.ahead
        if strength.shape[0] > n:
            strength[:n] *= cfg.h0
            strength[n:] *= cfg.s0
        total = float(strength.sum())
        vote = float(np.copysign(strength, work.side).sum())  # left minus right
        if abs(vote) > _TIE * total:
            return 1.0 if vote > 0.0 else -1.0
        return -1.0 if tx * my - ty * mx > 0.0 else 1.0


class _Work:
    """Work arrays, and views of them, for one hit count: made once and reused from step to
    step, so a step allocates little and does not pay for making views."""

    def __init__(self, count: int):
        self.count = count
        constants = np.zeros(7)
        operands = constants[:6].view(np.complex128)  # z0, conj(t), conj(v)
        self.constants = constants
        d = np.empty(count, dtype=np.complex128)
        # One complex array holds in turn the squares, d conj(v), d conj(t) and the weighted
        # hits: each is used up before the next is made, and the working set stays small.
        squares = product = np.empty(count, dtype=np.complex128)
        weight = np.zeros(count, dtype=np.complex128)  # the imaginary part stays zero
        fade = np.empty(count)
        side = np.empty(count)
        ahead = np.empty(count, dtype=bool)
        self.fade, self.side, self.ahead = fade, side, ahead
        self.key = np.empty(count)
        self.d, self.along = d, squares.real  # the latter once d conj(t) is in place
        self.views = (
            _PACK,
            constants.data,  # its buffer, which _PACK writes into
            operands[0:1].reshape(()),  # z0 = x0 + i y0
            operands[1:2].reshape(()),  # conj(t)
            operands[2:3].reshape(()),  # conj(v)
            constants[6:7].reshape(()),  # -1/sigma^2
            d,
            d.reshape(count, 1),  # the shape of an (N, 2) array seen as complex
            d.view(np.float64).reshape(count, 2),
            squares,
            squares.view(np.float64).reshape(count, 2),
            squares.real,  # dx^2 while the squares are there
            squares.imag,  # dy^2, later the sides
            squares.imag,
            fade,
            ahead,
            side,
            side.view(np.uint64).argmin,  # nearest on the left
            side.view(np.int64).argmin,  # nearest on the right
            weight,
            weight.real,
            product,
            product.real,  # Re(d conj(v))
            np.zeros((), dtype=np.complex128),  # the sum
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
