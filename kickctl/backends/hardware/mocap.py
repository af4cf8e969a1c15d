"""Robust goal-plane crossing from raw motion-capture frames of the ball: one fit, and the steps only it uses.

The paper's dominant error source was tracking: a passive marker tracker
(OptiTrack V120:Trio, about 120 Hz) sporadically misidentifies the ball's dot
pattern and reports it about one ball diameter away from where it is, and it
drops frames. This module turns the raw frames of one trial (world frame,
``NaN`` rows for dropped frames) into the ball's launch velocity and its
crossing of the goal plane ``x = plane_x``.

Method
------
1. *Segment.* The ball rests on the stand before the kick: its rest position is
   the median of the first valid frames. Launch is the first frame that starts
   a run of three frames moving steadily toward the goal; frames are used from
   just before it up to a short time after the ball has passed the plane.
2. *Hypothesise (RANSAC).* Minimal fits through three frames of a quadratic in
   time per axis (constant acceleration), kept only if the vertical
   acceleration is within a few m/s^2 of ``-g`` and the horizontal one is a
   plausible drag deceleration. Each is scored by a truncated quadratic loss
   (MSAC) over all frames; the best gives the inlier set. A misidentified frame
   is ~0.2 m off the arc and cannot join it.
3. *Refine.* On the inliers, two physical models are fitted with a robust loss
   (``scipy.optimize.least_squares``, ``loss="soft_l1"``): a drag-free ballistic
   arc (6 parameters) and an arc with linear drag ``a = g - c v`` (7 parameters,
   closed form; ``c`` stands for the quadratic drag ``k|v|`` at flight speed).
   The drag model is kept only if the data supports it (lower BIC and ``c > 0``).
   Inliers are re-identified with the refined model and it is refitted once.
4. *Bounce.* If the fitted arc reaches the ground before the plane, the frames
   after the landing are fitted as a new arc (up to ``max_arcs``); if only a
   few frames follow the landing (fewer than ``min_inliers``), a bounce arc
   constrained by the landing point and horizontal velocity is fitted through
   them (one parameter: the upward speed); with none, the crossing is taken
   at ball height where the arc comes down.
5. *Cross.* The crossing time solves ``x(t) = plane_x`` on the last arc; the
   crossing is ``(y, z)`` there. The launch velocity is the first arc's velocity
   when it leaves the rest position.

A flight is infeasible ("tracking") when too few frames fit, the fit residual
is too large, or the crossing would be extrapolated too far beyond the data;
"no_crossing" when the ball plainly never reaches the plane; "missed" when the
ball never moves.

The fit result (:class:`~kickctl.backends.tracking.FlightFit`), the arc model,
the tracker model that produces such frames and the naive baseline
(:func:`~kickctl.backends.tracking.plain_fit`: ordinary least squares over every
frame, no rejection) are in :mod:`kickctl.backends.tracking`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq, least_squares

from kickctl.backends.physics import GRAVITY
from kickctl.backends.tracking import FlightFit, arc_position, arc_velocity, ballistic_fit

__all__ = ["fit_flight"]


@dataclass
class _Arc:
    params: np.ndarray
    t_ref: float
    idx: np.ndarray          # indices (into the valid-frame arrays) of the inliers
    rms: float
    model: str

    def pos(self, t) -> np.ndarray:
        return arc_position(self.params, np.atleast_1d(np.asarray(t, float)) - self.t_ref)

    def vel(self, t: float) -> np.ndarray:
        return arc_velocity(self.params, t - self.t_ref)

    def time_at_x(self, x: float, t_lo: float, t_hi: float) -> float | None:
        """First time in [t_lo, t_hi] where the arc's x equals ``x`` (x must be increasing)."""
        g = lambda tt: float(self.pos(tt)[0, 0]) - x
        lo, hi = g(t_lo), g(t_hi)
        if lo > 0 or hi < 0:
            return None
        return brentq(g, t_lo, t_hi, xtol=1e-9)

    def time_at_z(self, z: float, t_lo: float, t_hi: float) -> float | None:
        """First time in (t_lo, t_hi] where the arc descends through height ``z``."""
        ts = np.linspace(t_lo, t_hi, 400)
        zs = self.pos(ts)[:, 2] - z
        down = np.nonzero((zs[:-1] >= 0) & (zs[1:] < 0))[0]
        if len(down) == 0:
            return None
        i = down[0]
        return brentq(lambda tt: float(self.pos(tt)[0, 2]) - z, ts[i], ts[i + 1], xtol=1e-9)


# ---------------------------------------------------------------------------
# fitting pieces
# ---------------------------------------------------------------------------
def _ransac_quadratic(t: np.ndarray, p: np.ndarray, thr: float, rng: np.random.Generator,
                      n_hyp: int, min_span: float) -> np.ndarray:
    """Best inlier mask of constant-acceleration arcs through 3 frames (MSAC score)."""
    n = len(t)
    if n < 3:
        return np.ones(n, bool)
    tm = t - t.mean()
    # candidate triples: sorted random draws, plus deterministic evenly spread ones
    trip = np.sort(rng.integers(0, n, size=(n_hyp, 3)), axis=1)
    q = np.linspace(0, n - 1, 7).round().astype(int)
    grid = np.array([(q[i], q[j], q[k]) for i in range(7) for j in range(i + 1, 7) for k in range(j + 1, 7)])
    trip = np.vstack([trip, grid])
    ta, tb, tc = tm[trip[:, 0]], tm[trip[:, 1]], tm[trip[:, 2]]
    ok = (tb - ta > 1e-6) & (tc - tb > 1e-6) & (tc - ta >= min_span)
    trip, ta, tb, tc = trip[ok], ta[ok], tb[ok], tc[ok]
    if len(trip) == 0:
        return np.ones(n, bool)
    pa, pb, pc = p[trip[:, 0]], p[trip[:, 1]], p[trip[:, 2]]
    # divided differences: p(t) = pa + d1 (t - ta) + acc/2 (t - ta)(t - tb)
    d1 = (pb - pa) / (tb - ta)[:, None]
    d2 = ((pc - pb) / (tc - tb)[:, None] - d1) / (tc - ta)[:, None]   # = acc / 2
    acc = 2 * d2
    plausible = ((acc[:, 2] > -GRAVITY - 4.0) & (acc[:, 2] < -GRAVITY + 2.0)
                 & (np.abs(acc[:, 1]) < 4.0) & (acc[:, 0] < 1.0) & (acc[:, 0] > -8.0))
    if not np.any(plausible):
        plausible[:] = True
    trip, ta, tb, pa, d1, d2 = trip[plausible], ta[plausible], tb[plausible], pa[plausible], d1[plausible], d2[plausible]
    dt_a = tm[None, :] - ta[:, None]
    dt_b = tm[None, :] - tb[:, None]
    pred = pa[:, None, :] + d1[:, None, :] * dt_a[..., None] + d2[:, None, :] * (dt_a * dt_b)[..., None]
    r2 = np.sum((pred - p[None]) ** 2, axis=2)
    cost = np.minimum(r2, thr**2).sum(axis=1)
    best = int(np.argmin(cost))
    return r2[best] < thr**2


def _robust_refine(t: np.ndarray, p: np.ndarray, t_ref: float, init: np.ndarray, scale: float,
                   drag: bool) -> tuple[np.ndarray, float]:
    """Robust (soft-L1) fit of a ballistic or linear-drag arc; returns params and cost."""
    x0 = np.concatenate([init[:6], [0.02]]) if drag else init[:6]
    tau = t - t_ref

    def res(x):
        return (arc_position(x, tau) - p).ravel()

    bounds = (-np.inf, np.inf)
    if drag:
        lo = np.full(7, -np.inf)
        hi = np.full(7, np.inf)
        lo[6], hi[6] = -0.5, 3.0
        bounds = (lo, hi)
    sol = least_squares(res, x0, loss="soft_l1", f_scale=scale, bounds=bounds, x_scale="jac",
                        max_nfev=200)
    return sol.x, float(np.sum(sol.fun**2))


def _fit_arc(t: np.ndarray, p: np.ndarray, idx_all: np.ndarray, *, thr: float, jitter: float,
             rng: np.random.Generator, n_hyp: int, drag_mode: str, min_inliers: int) -> _Arc | None:
    """Fit one arc to frames ``idx_all`` (indices into t, p) with outlier rejection."""
    if len(idx_all) < min_inliers:
        return None
    ts, ps = t[idx_all], p[idx_all]
    span = ts[-1] - ts[0]
    mask = _ransac_quadratic(ts, ps, thr, rng, n_hyp, min_span=0.3 * span)
    if mask.sum() < min_inliers:
        return None
    t_ref = float(ts[mask][0])
    for _ in range(2):
        ti, pi = ts[mask], ps[mask]
        init = ballistic_fit(ti, pi, t_ref)
        candidates = []
        if drag_mode in ("auto", "off"):
            prm, _ = _robust_refine(ti, pi, t_ref, init, jitter, drag=False)
            candidates.append(("ballistic", prm))
        if drag_mode in ("auto", "on") and len(ti) >= min_inliers + 2:
            prm, _ = _robust_refine(ti, pi, t_ref, init, jitter, drag=True)
            candidates.append(("drag", prm))
        m = 3 * len(ti)
        best = None
        for name, prm in candidates:
            rss = float(np.sum((arc_position(prm, ti - t_ref) - pi) ** 2))
            bic = m * math.log(max(rss / m, 1e-14)) + len(prm) * math.log(m)
            if name == "drag" and drag_mode == "auto" and prm[6] <= 0:
                continue
            if best is None or bic < best[0]:
                best = (bic, name, prm)
        _, name, prm = best
        # re-identify inliers with the refined model
        r = np.linalg.norm(arc_position(prm, ts - t_ref) - ps, axis=1)
        new_mask = r < thr
        if new_mask.sum() < min_inliers:
            break
        if np.array_equal(new_mask, mask):
            break
        mask = new_mask
    r_in = np.linalg.norm(arc_position(prm, ts[mask] - t_ref) - ps[mask], axis=1)
    return _Arc(params=prm, t_ref=t_ref, idx=idx_all[mask], rms=float(np.sqrt(np.mean(r_in**2))),
                model=name)


def _segment(t: np.ndarray, p: np.ndarray, plane_x: float, after: float, move_step: float):
    """Rest position, launch index and end of the flight window (indices into valid frames)."""
    n = len(t)
    k = min(5, n)
    rest = np.median(p[:k], axis=0)
    dx = np.diff(p[:, 0])
    steady = dx > move_step
    launch = None
    for i in range(n - 3):
        if steady[i] and steady[i + 1] and steady[i + 2] and p[i + 1, 0] > rest[0] + 0.5 * move_step:
            launch = i
            break
    if launch is None:
        return rest, None, None
    # end: some time after the first steady passage of the plane
    past = np.nonzero(p[launch:, 0] > plane_x)[0]
    end = n
    for j in past:
        j = launch + j
        if j + 2 < n and p[j + 1, 0] > plane_x and p[j + 2, 0] > plane_x:
            end = int(np.searchsorted(t, t[j] + after, side="right"))
            break
    return rest, launch, end


def fit_flight(t, pos, *, plane_x: float, ball_radius: float = 0.11, inlier_threshold: float = 0.03,
               jitter: float = 0.004, drag: str = "auto", max_residual: float = 0.015,
               min_inliers: int = 8, max_extrapolation: float = 0.6, max_arcs: int = 3,
               after_plane: float = 0.1, n_hypotheses: int = 400,
               rng: np.random.Generator | None = None) -> FlightFit:
    """Measure a trial's launch velocity and goal-plane crossing from raw ball frames.

    Parameters
    ----------
    t : array_like, shape (n,)
        Frame times (s), increasing.
    pos : array_like, shape (n, 3)
        Ball positions in the world frame (m); rows of NaN are dropped frames.
        The record must start with the ball at rest, before the kick.
    plane_x : float
        The goal plane ``x = plane_x`` (m).
    ball_radius : float
        Ball radius (m): an arc lands when its centre descends to this height.
    inlier_threshold : float
        A frame farther than this (m) from the arc is an outlier. Must be well
        below a misidentification jump (about one ball diameter).
    jitter : float
        Expected per-frame tracker noise (m); the robust loss's scale.
    drag : {"auto", "on", "off"}
        Whether the refined arc may include linear drag (``auto``: if BIC says so).
    max_residual : float
        An inlier RMS above this (m) makes the flight infeasible.
    min_inliers : int
        Fewest inlier frames an arc needs.
    max_extrapolation : float
        Farthest (m, along x) the crossing may lie beyond the last inlier frame.
    max_arcs : int
        Arcs fitted at most (bounces before the plane).
    after_plane : float
        Seconds of frames kept after the ball has passed the plane.
    n_hypotheses : int
        Random RANSAC triples (plus a fixed grid of spread ones).
    rng : numpy.random.Generator, optional
        Source of the RANSAC draws; ``None`` uses a fixed seed, so a fit is a
        pure function of its input.

    Returns
    -------
    FlightFit
    """
    rng = np.random.default_rng(0x5EED) if rng is None else rng
    t = np.asarray(t, float).ravel()
    pos = np.asarray(pos, float).reshape(-1, 3)
    valid = np.all(np.isfinite(pos), axis=1) & np.isfinite(t)
    n_dropped = int(np.count_nonzero(~valid))
    vidx = np.nonzero(valid)[0]
    tv, pv = t[valid], pos[valid]
    out = FlightFit(feasible=False, n_dropped=n_dropped, inliers=np.zeros(len(t), bool))
    if len(tv) < min_inliers + 3:
        out.reason, out.detail = "tracking", f"only {len(tv)} valid frames"
        return out
    # frames move at least ~1 m/s toward the goal once kicked
    med_dt = float(np.median(np.diff(tv)))
    rest, launch, end = _segment(tv, pv, plane_x, after_plane, move_step=1.0 * med_dt)
    if launch is None:
        moved = np.linalg.norm(pv - rest, axis=1)
        if np.median(moved) < 0.05:
            out.reason, out.detail = "missed", "the ball never left its rest position"
        else:
            out.reason, out.detail = "tracking", "no steady flight toward the goal found"
        return out
    start = max(launch - 1, 0)
    window = np.arange(start, end)
    out.n_frames = len(window)
    kw = dict(thr=inlier_threshold, jitter=jitter, rng=rng, n_hyp=n_hypotheses, drag_mode=drag,
              min_inliers=min_inliers)
    arcs: list[_Arc] = []
    remaining = window
    cross_t = None
    fallback = None      # time of a crossing just after a landing, if no later arc fits
    short = None         # a short bounce arc through the last few frames, if that is all there is
    t_from = None        # an arc after a bounce is valid from the previous landing on
    while len(arcs) < max_arcs:
        arc = _fit_arc(tv, pv, remaining, **kw)
        if arc is None:
            break
        arcs.append(arc)
        fallback = None
        t_lo = float(tv[arc.idx[0]]) if t_from is None else min(t_from, float(tv[arc.idx[0]]))
        t_hi = float(tv[remaining[-1]]) + 1.0
        t_land = arc.time_at_z(ball_radius, t_lo, t_hi)
        t_x = arc.time_at_x(plane_x, t_lo, t_land if t_land is not None else t_hi)
        if t_x is not None:
            cross_t = t_x
            break
        if t_land is None:
            break
        # the ball lands just before the plane: its centre crosses at about ball height
        t_sink = arc.time_at_z(0.5 * ball_radius, t_lo, t_hi)
        t_x = arc.time_at_x(plane_x, t_lo, t_sink if t_sink is not None else t_hi)
        if t_x is not None:
            fallback = t_x
        # bounce before the plane: continue with the frames after landing
        remaining = remaining[tv[remaining] > t_land + 0.004]
        t_from = t_land
        if len(remaining) < min_inliers:
            # too few frames for a free arc: a bounce arc constrained by the landing state
            short = _short_bounce(arc, t_land, tv, pv, remaining, plane_x, inlier_threshold, ball_radius)
            if short is not None:
                fallback = None
            break
    if cross_t is None and fallback is not None:
        cross_t = fallback
    if not arcs:
        out.reason, out.detail = "tracking", "no ballistic arc fits the frames"
        return out
    used = np.concatenate([a.idx for a in arcs] + ([short["idx"]] if short is not None else []))
    out.inliers[vidx[used]] = True
    out.n_inliers = len(used)
    out.n_outliers = out.n_frames - out.n_inliers
    out.arcs = len(arcs) + (short is not None)
    last = arcs[-1]
    out.model, out.drag = last.model, float(last.params[6]) if len(last.params) > 6 else 0.0
    sq = sum(a.rms**2 * len(a.idx) for a in arcs)
    out.residual_rms = float(math.sqrt(sq / sum(len(a.idx) for a in arcs)))   # of the free arcs
    first = arcs[0]
    t0 = float(tv[first.idx[0]])
    t_launch = first.time_at_x(rest[0], t0 - 0.2, t0) if first.pos(t0)[0, 0] >= rest[0] else t0
    out.launch_time = float(t_launch if t_launch is not None else t0)
    out.launch_velocity = first.vel(out.launch_time)
    if short is not None:
        cross_t = short["time"]
    if cross_t is None:
        if float(np.max(pv[window, 0])) < plane_x - max_extrapolation and arcs[-1].time_at_x(
                plane_x, float(tv[last.idx[0]]), float(tv[last.idx[0]]) + 5.0) is None:
            out.reason, out.detail = "no_crossing", "the ball does not reach the goal plane"
        else:
            out.reason, out.detail = "tracking", "the fitted flight does not reach the goal plane"
        return out
    last_x = float(np.max(pv[used, 0]))
    if plane_x - last_x > max_extrapolation:
        out.reason = "tracking"
        out.detail = f"crossing extrapolated {plane_x - last_x:.2f} m beyond the last frame"
        return out
    if out.residual_rms > max_residual:
        out.reason = "tracking"
        out.detail = f"fit residual {out.residual_rms * 1000:.1f} mm exceeds {max_residual * 1000:.0f} mm"
        return out
    out.crossing_time = float(cross_t)
    out.crossing = short["crossing"].copy() if short is not None else last.pos(cross_t)[0, 1:3].copy()
    out.crossing[1] = max(out.crossing[1], ball_radius)   # the centre never passes below ball height
    out.feasible = True
    out.detail = (f"{out.model} fit{' + short bounce' if short is not None else ''}, "
                  f"{out.n_inliers}/{out.n_frames} frames, rms {out.residual_rms * 1000:.1f} mm")
    return out


def _short_bounce(arc: _Arc, t_land: float, tv: np.ndarray, pv: np.ndarray, idx: np.ndarray,
                  plane_x: float, thr: float, radius: float) -> dict[str, Any] | None:
    """The crossing on a bounce seen in only a few frames.

    The ball leaves the ground where the arc lands, with the arc's horizontal
    velocity (drag and the bounce's friction are neglected over this short
    span) and an unknown upward speed, estimated as the median over the frames
    whose horizontal position agrees with that motion.
    """
    p_l = arc.pos(t_land)[0]
    v_l = arc.vel(t_land)
    if v_l[0] <= 0 or len(idx) == 0:
        return None
    tau = tv[idx] - t_land
    P = pv[idx]
    ok = tau > 1e-4
    ok &= np.linalg.norm(P[:, :2] - (p_l[:2] + np.outer(tau, v_l[:2])), axis=1) < thr
    if not np.any(ok):
        return None
    vz = (P[ok, 2] - p_l[2] + 0.5 * GRAVITY * tau[ok] ** 2) / tau[ok]
    vz_up = float(np.median(vz))
    z_fit = p_l[2] + vz_up * tau - 0.5 * GRAVITY * tau**2
    ok &= np.abs(P[:, 2] - z_fit) < thr
    if vz_up <= 0 or not np.any(ok):
        return None
    tc = (plane_x - p_l[0]) / v_l[0]
    z = p_l[2] + vz_up * tc - 0.5 * GRAVITY * tc**2
    if tc < 0 or z < radius:
        return None
    return {"time": t_land + tc, "crossing": np.array([p_l[1] + v_l[1] * tc, z]), "idx": idx[ok]}
