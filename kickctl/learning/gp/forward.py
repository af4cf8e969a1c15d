"""The Gaussian-process forward model, (x0 projection, h) -> xf projection, and its solve for h: one model and its query.

:meth:`GPForward.solve` finds the h in a box whose predicted outcome is nearest
a target: a redundant h makes the inverse map one-to-many, the forward map is
always a function. It minimises the posterior's squared miss plus a weighted
latent variance from several starts (the stored h nearest the target by the
model's own prediction, :mod:`kickctl.learning.gp.screen`, and random points)
by proximal rounds of projected Newton, compiled
(:func:`kickctl.learning.gp.compiled.proximal_newton`) or in numpy
(:func:`kickctl.learning.gp.optim.box_newton` on
:meth:`kickctl.learning.gp.posterior._Stack.objective`, the reference:
``COMPILED_SOLVE = False``); the two agree to rounding, so they make the same
decisions (tests/learning/gp/test_compiled.py).
"""

from __future__ import annotations

import math
from numbers import Integral
from typing import Callable, Sequence

import numpy as np

from kickctl.learning.gp._scheduled import _matrix, _Model, _one_blas_thread, _vector
from kickctl.learning.gp.compiled import proximal_newton
from kickctl.learning.gp.optim import box_newton, first_of_tied
from kickctl.learning.gp.screen import _Screen
from kickctl.learning.params import GPSolveParams

__all__ = ["GPForward", "AT_BOUND", "COMPILED_SOLVE", "NEWTON_OPTIONS", "REGULARISER", "PROXIMAL_ROUNDS", "BOUNDARY_BISECTIONS"]

_SOLVE = GPSolveParams()


class GPForward(_Model):
    """Gaussian-process forward model: (x0 projection, h), both normalised -> xf projection.

    Parameters are those of :class:`~kickctl.learning.gp.GPInverse`.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> H = rng.random((40, 2))
    >>> model = GPForward(seed=1).fit(np.empty((40, 0)), H, H @ [[1.0, 0.5], [0.0, 1.0]])
    >>> h, info = model.solve([], [0.6, 0.8], [0, 0], [1, 1], rng=np.random.default_rng(2))
    >>> np.round(h, 3).tolist(), info["residual"] < 1e-6
    ([0.6, 0.5], True)
    """

    _screen: _Screen | None = None  # the data starts' screen of the last fit

    def fit(self, X0, H, XF, carried: int = 0) -> GPForward:
        """The model for the experiences ``(X0[i], H[i]) -> XF[i]``, in this order.

        Parameters
        ----------
        X0 : array_like, shape (n, d0)
            Normalised x0 projections (``d0`` may be 0).
        H : array_like, shape (n, dh)
            Normalised h components.
        XF : array_like, shape (n, p)
            Achieved xf projections, output units.
        carried : int, default 0
            How many of the first experiences come from another run; they
            change only the refit schedule (:func:`~kickctl.learning.gp.carried_refit_sizes`).

        Returns
        -------
        self
        """
        H = _matrix("H", H)
        X0 = _matrix("X0", X0, n=len(H))
        XF = _matrix("XF", XF, n=len(H))
        if len(H) == 0:
            raise ValueError("GPForward needs at least one experience to fit (got none)")
        self._gp.fit(np.concatenate([X0, H], axis=1), XF, carried)
        self._dims = (X0.shape[1], H.shape[1], XF.shape[1])
        self._screen = _Screen.grown(self._screen, self._gp, X0.shape[1], H)
        return self

    def _inputs(self, x0_u: np.ndarray, H: np.ndarray) -> np.ndarray:
        """Model inputs ``[x0_u, h]`` for each row of H (both already checked)."""
        return np.concatenate([np.broadcast_to(x0_u, (len(H), len(x0_u))), H], axis=1)

    def _check_fitted(self) -> tuple[int, int, int]:
        if self._dims is None:
            raise RuntimeError("GPForward is not fitted yet: call fit(X0, H, XF) first")
        return self._dims

    def predict(self, x0_u, h) -> tuple[np.ndarray, dict]:
        """Posterior mean of the outcome of ``h`` at ``x0_u``.

        Returns
        -------
        xf : ndarray, shape (p,)
        info : dict
            ``std`` (latent posterior standard deviation per output, output
            units), ``predicted_error`` (its norm, output units) and ``noise_std``
            (the fitted observation noise's standard deviation per output, which an
            outcome adds).
        """
        d0, dh, _ = self._check_fitted()
        z = self._inputs(_vector("x0_u", x0_u, d0), _vector("h", h, dh)[None, :])
        mean, var = self._gp.evaluate(z)
        std = np.sqrt(var[0])
        return mean[0], {"std": std, "predicted_error": float(np.linalg.norm(std)), "noise_std": self._gp.noise_std()}

    def predict_many(self, X0, H) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict` for the rows of ``X0`` (k, d0) and ``H`` (k, dh) in one evaluation of the posterior:
        the means (k, p) and latent standard deviations (k, p), output units."""
        d0, dh, _ = self._check_fitted()
        H = _matrix("H", H)
        X0 = _matrix("X0", X0, n=len(H))
        if X0.shape[1] != d0 or H.shape[1] != dh:
            raise ValueError(f"X0 and H must have {d0} and {dh} columns (got {X0.shape[1]} and {H.shape[1]})")
        mean, var = self._gp.evaluate(np.concatenate([X0, H], axis=1))
        return mean, np.sqrt(var)

    def _check_solve(self, starts, data_starts, variance_weight) -> int:
        if isinstance(starts, bool) or not isinstance(starts, Integral) or starts < 1:
            raise ValueError(f"starts must be a whole number >= 1 (got {starts!r})")
        n_data = math.ceil(starts / 2) if data_starts is None else data_starts
        if isinstance(n_data, bool) or not isinstance(n_data, Integral) or not 0 <= n_data <= starts:
            raise ValueError(f"data_starts must be a whole number in 0..starts (got {data_starts!r})")
        if not (math.isfinite(variance_weight) and variance_weight >= 0):
            raise ValueError(f"variance_weight must be a finite number >= 0 (got {variance_weight!r})")
        return int(n_data)

    def _objective(self, Z: np.ndarray, T: np.ndarray, w: float, order: int, unit: float):
        """``J`` at the inputs Z (m, d) for the targets T (m, p), and with ``order`` 1 and 2 its gradient
        (m, dh) and Hessian (m, dh, dh) with respect to h, all divided by ``unit`` (the outputs' total
        variance)."""
        J, g, H = self._gp.stack.objective(Z, T, w, order, self._dims[0])
        return J / unit, (g / unit if order >= 1 else None), (H / unit if order >= 2 else None)

    def _proximal_rounds(self, X0, T, anchor, low, high, w: float, rho: float, unit: float):
        """The solve's proximal rounds in numpy (the reference of :func:`~kickctl.learning.gp.compiled.
        proximal_newton`): :func:`~kickctl.learning.gp.optim.box_newton` on ``J / unit + rho ||h - anchor||^2``
        from ``anchor``, the anchor moved to each round's end but the last's. Returns (end points, values,
        last anchor, iterations per row)."""
        dh = anchor.shape[1]

        def fun(idx, H, order):
            J, g, Hs = self._objective(np.concatenate([X0[idx], H], axis=1), T[idx], w, order, unit)
            dev = H - anchor[idx]
            J = J + rho * np.einsum("me,me->m", dev, dev)
            if order >= 1:
                g = g + 2.0 * rho * dev
            if order >= 2:
                Hs = Hs + 2.0 * rho * np.eye(dh)
            return J, g, Hs

        H, iterations = anchor.copy(), 0
        for r in range(PROXIMAL_ROUNDS):
            H, J, its = box_newton(fun, H, low, high, **NEWTON_OPTIONS)
            iterations = iterations + its
            if r < PROXIMAL_ROUNDS - 1:
                anchor = H.copy()
        return H, J, anchor, iterations

    def solve(self, x0_u, target, h_low, h_high, *, starts: int = _SOLVE.starts, rng: np.random.Generator,
              data_starts: int | None = _SOLVE.data_starts, variance_weight: float = _SOLVE.variance_weight,
              feasible: Callable[[np.ndarray], np.ndarray] | None = None) -> tuple[np.ndarray, dict]:
        """The h in the box whose predicted outcome at ``x0_u`` is nearest ``target``.

        Minimises ``J(h) = ||mean(x0_u, h) - target||^2 + variance_weight *
        sum(var(x0_u, h))`` over ``h_low <= h <= h_high`` from several starts by
        a projected Newton method (:func:`~kickctl.learning.gp.optim.box_newton`) with the analytic
        gradient and Hessian of the posterior, all starts advanced together in
        one vectorised computation but each on its own path; the best end point
        wins (the first among equals). ``variance_weight = 1`` makes J the
        posterior expectation of the squared outcome error, which keeps the
        solution where the model has data; 0 (default) trusts the mean alone.

        Parameters
        ----------
        x0_u : array_like, shape (d0,)
            Normalised x0 projection.
        target : array_like, shape (p,)
            Wanted xf projection, output units.
        h_low, h_high : array_like, shape (dh,)
            The box, normalised h units.
        starts : int, default 8
            Number of starts in all (fewer while the model holds fewer
            distinct h than ``data_starts``).
        rng : numpy.random.Generator
            Draws the random starts: exactly ``starts - data_starts`` uniform
            points in the box, in one call, whatever the data.
        data_starts : int, optional
            How many starts are stored h (default ``ceil(starts / 2)``): those
            with the least ``J`` at ``x0_u``, i.e. the experiences nearest the
            target by the model's own prediction for this x0, each distinct h
            once, clipped into the box.
        variance_weight : float, default 0.0
            Weight of the posterior variance in ``J`` (>= 0).
        feasible : callable, optional
            ``feasible(H) -> bool array``: which rows of ``H`` (k, dh), normalised h, the world would
            execute. With it the answer is the best feasible point found (:meth:`_feasible_choice`):
            the optimum if it is feasible, else the least ``J`` among the feasible end points and
            starts and the feasibility boundary on the segment from the best of them to the optimum.

        Returns
        -------
        h : ndarray, shape (dh,)
        info : dict
            ``predicted`` (mean outcome at h), ``std`` (its latent standard
            deviation), ``noise_std`` (the fitted observation noise's standard
            deviation per output, which an outcome adds), ``residual`` (``||predicted - target||``),
            ``predicted_error`` (``sqrt(residual^2 + ||std||^2)``, the expected
            outcome error), ``objective`` (``J(h)``), ``starts`` and
            ``data_starts`` (numbers used), ``iterations`` (Newton iterations, all starts), ``at_bound``
            (some component of h that the box leaves free lies on its low or high end: the box
            holds the answer, see :data:`AT_BOUND`); with
            ``feasible``, also ``feasible`` (False when no point found is: ``h`` is then the
            unconstrained optimum, which must not be executed), ``constrained`` (the optimum was
            infeasible) and ``checks`` (rows asked of ``feasible``).
        """
        return self.solve_many([x0_u], [target], [h_low], [h_high], starts=starts, rngs=[rng],
                               data_starts=data_starts, variance_weight=variance_weight,
                               feasible=None if feasible is None else [feasible])[0]

    def solve_many(self, x0_u, targets, h_low, h_high, *, starts: int = _SOLVE.starts,
                   rngs: Sequence[np.random.Generator], data_starts: int | None = _SOLVE.data_starts,
                   variance_weight: float = _SOLVE.variance_weight,
                   feasible: Sequence[Callable[[np.ndarray], np.ndarray] | None] | None = None
                   ) -> list[tuple[np.ndarray, dict]]:
        """:meth:`solve` for several conditions at once: row ``i`` of ``x0_u``, ``targets``, ``h_low``,
        ``h_high`` with ``rngs[i]`` (and ``feasible[i]``); the same answers as one :meth:`solve` per
        condition (each start follows its own path; only the vectorised arithmetic is shared)."""
        d0, dh, p = self._check_fitted()
        k = len(rngs)
        rows = [(_vector("x0_u", x, d0), _vector("target", t, p), _vector("h_low", lo, dh), _vector("h_high", hi, dh))
                for x, t, lo, hi in zip(_rows(x0_u, k), _rows(targets, k), _rows(h_low, k), _rows(h_high, k))]
        if len(rows) != k:
            raise ValueError(f"need one x0_u, target, h_low and h_high per generator (got {len(rows)} for {k})")
        for _, _, low, high in rows:
            if (low > high).any():
                raise ValueError(f"h_low must not exceed h_high (got {low.tolist()} and {high.tolist()})")
        n_req = self._check_solve(starts, data_starts, variance_weight)
        w = float(variance_weight)
        # J is divided by the outputs' total variance over the data: the same minimiser,
        # and the tolerances then mean the same whatever the output units
        unit = float(sum((post.y_std**2).sum() for post in self._gp.posteriors))
        n_data = min(n_req, len(self._screen.stored))
        H0, cond, counts = [], [], []
        with _one_blas_thread():
            for i, ((x0, target, low, high), rng) in enumerate(zip(rows, rngs)):
                random_starts = rng.uniform(low, high, size=(starts - n_req, dh))
                H0 += [self._screen.data_starts(x0, target, n_data, w, low, high, unit), random_starts]
                cond += [i] * (n_data + len(random_starts))
                counts.append(n_data + len(random_starts))
            cond = np.asarray(cond, int)
            X0 = np.array([rows[i][0] for i in cond]).reshape(len(cond), d0)
            T = np.array([rows[i][1] for i in cond]).reshape(len(cond), p)
            low = np.array([rows[i][2] for i in cond]).reshape(len(cond), dh)
            high = np.array([rows[i][3] for i in cond]).reshape(len(cond), dh)

            anchor = np.clip(np.concatenate(H0), low, high)
            begun = anchor.copy()  # the starts, for a feasible choice
            rho = REGULARISER
            # proximal-point rounds: each re-anchors the regulariser where the last ended, so its pull off
            # the valley shrinks by rho / (rho + curvature) per round while nothing moves along it
            if COMPILED_SOLVE:
                st = self._gp.stack
                H, J, _, _, anchor, iterations = proximal_newton(
                    st.X, st.Linv, st.alpha, st.y_mean, st.y_std, st.s2, st.constant, st.length, X0, T, anchor,
                    low, high, w, unit, rho, PROXIMAL_ROUNDS, **NEWTON_OPTIONS)
            else:
                H, J, anchor, iterations = self._proximal_rounds(X0, T, anchor, low, high, w, rho, unit)
            dev = H - anchor
            J = J - rho * np.einsum("me,me->m", dev, dev)  # J itself: what the starts compete on
            noise_std = self._gp.noise_std()
            out, first = [], 0
            for i, (x0, target, _, _) in enumerate(rows):
                j = first + first_of_tied(J[first:first + counts[i]])
                first += counts[i]
                h = H[j].copy()
                check = None if feasible is None else feasible[i]
                extra = {}
                if check is not None:
                    mine = slice(first - counts[i], first)
                    h, extra = self._feasible_choice(check, x0, target, w, h, H[mine], begun[mine],
                                                     rows[i][2], rows[i][3])
                xf, info = self.predict(x0, h)
                residual = float(np.linalg.norm(xf - target))
                extra["at_bound"] = _at_bound(h, rows[i][2], rows[i][3])
                objective = float(J[j] * unit) if not extra.get("constrained") else self._J(x0, target, w, h[None])[0]
                out.append((h, {"predicted": xf, "std": info["std"], "noise_std": noise_std, "residual": residual,
                                "predicted_error": math.hypot(residual, info["predicted_error"]),
                                "objective": objective, "starts": counts[i], "data_starts": n_data,
                                "iterations": int(iterations[cond == i].sum()), **extra}))
        return out

    def _J(self, x0_u: np.ndarray, target: np.ndarray, w: float, H: np.ndarray) -> np.ndarray:
        """The solve's objective ``||mean - target||^2 + w sum(var)`` (output units) at the rows of ``H``."""
        mean, var = self._gp.evaluate(self._inputs(x0_u, H))
        r = mean - target
        return np.einsum("mp,mp->m", r, r) + w * var.sum(axis=1)

    def _feasible_choice(self, feasible, x0_u, target, w: float, optimum: np.ndarray, ends: np.ndarray,
                         begun: np.ndarray, low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, dict]:
        """The best feasible point near the solve's answer, and what was found.

        The optimum itself if it is feasible (one check: the answer is then the
        unconstrained one). Otherwise the candidates are the feasible end points
        and starts of the solve (one batched check); the :data:`BOUNDARY_ANCHORS`
        of them with the least ``J`` are anchors, and :data:`BOUNDARY_BISECTIONS`
        halvings of the segment from each to the optimum find the feasibility
        boundary along it, the anchor's side kept (so every point returned passed
        the check). The least ``J`` among the best anchor and the boundary points
        is refined by a compass search over the feasible set (:meth:`_compass`):
        where the optimum lies beyond the boundary, the best feasible kick is on
        it, and the segments alone find a point of it facing the optimum, not the
        best one. No feasible end point or start: every stored h is a candidate;
        none feasible: the optimum with ``feasible`` False.
        """
        checks = 1
        if bool(feasible(optimum[None])[0]):
            return optimum, {"feasible": True, "constrained": False, "checks": checks}
        cand = np.concatenate([ends, begun])
        ok = np.asarray(feasible(cand), bool)
        checks += len(cand)
        if not ok.any():  # the last resort: every stored h, clipped into the box
            cand = np.clip(self._screen.stored, low, high)
            ok = np.asarray(feasible(cand), bool)
            checks += len(cand)
        if not ok.any():
            return optimum, {"feasible": False, "constrained": True, "checks": checks}
        cand = cand[ok]
        Jc = self._J(x0_u, target, w, cand)
        # the boundary along the segments from the best few feasible candidates toward the optimum; where the
        # feasible set is convex near the optimum, the best of these approaches the constrained optimum
        anchors = cand[np.argsort(Jc, kind="stable")[:BOUNDARY_ANCHORS]]
        lo, hi = np.zeros(len(anchors)), np.ones(len(anchors))
        for _ in range(BOUNDARY_BISECTIONS):
            mid = 0.5 * (lo + hi)
            ok = np.asarray(feasible(anchors + mid[:, None] * (optimum - anchors)), bool)
            checks += len(anchors)
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        points = np.concatenate([anchors[:1], anchors + lo[:, None] * (optimum - anchors)])
        J = self._J(x0_u, target, w, points)
        j = first_of_tied(J)
        h, checks = self._compass(feasible, x0_u, target, w, points[j], J[j], optimum, low, high, checks)
        return h, {"feasible": True, "constrained": True, "checks": checks}

    def _compass(self, feasible, x0_u, target, w: float, h: np.ndarray, J: float, optimum: np.ndarray,
                 low: np.ndarray, high: np.ndarray, checks: int) -> tuple[np.ndarray, int]:
        """Compass search (Kolda, Lewis & Torczon 2003) for ``J`` over the feasible part of the box from the
        feasible ``h``, infeasible trial points rejected (the extreme barrier): each round tries ``h`` plus
        and minus the step along every h axis and toward the optimum, moves to the best that is feasible and
        lowers ``J``, else halves the step; from :data:`COMPASS_STEP` down to :data:`COMPASS_MIN_STEP`.
        Every point it returns passed ``feasible``. Returns (h, checks so far)."""
        dh = len(h)
        step = COMPASS_STEP
        for _ in range(COMPASS_ROUNDS):
            if step < COMPASS_MIN_STEP:
                break
            toward = optimum - h
            norm = float(np.linalg.norm(toward))
            dirs = np.concatenate([np.eye(dh), -np.eye(dh)] + ([toward[None] / norm] if norm > 0 else []))
            trial = np.clip(h + step * dirs, low, high)
            Jt = self._J(x0_u, target, w, trial)
            better = Jt < J
            if better.any():
                order = np.flatnonzero(better)[np.argsort(Jt[better], kind="stable")]
                ok = np.asarray(feasible(trial[order]), bool)
                checks += len(order)
                if ok.any():
                    k = order[int(np.argmax(ok))]
                    h, J = trial[k], Jt[k]
                    continue
            step *= 0.5
        return h.copy(), checks


def _at_bound(h: np.ndarray, low: np.ndarray, high: np.ndarray) -> bool:
    """Whether a component of ``h`` that the box leaves free (low < high) lies on the box's low or high end
    (to :data:`AT_BOUND`): the box, not the model, holds the answer there."""
    free = high - low > AT_BOUND
    return bool(np.any(free & ((h <= low + AT_BOUND) | (h >= high - AT_BOUND))))


def _rows(value, k: int) -> list:
    """The k rows of a (k, d) array-like (d may be 0)."""
    a = np.asarray(value, dtype=float)
    return list(a.reshape(k, -1)) if a.size or k == 0 else [np.empty(0)] * k


#: Halvings of each segment from a feasible candidate to an infeasible optimum
#: (:meth:`GPForward._feasible_choice`): the boundary is found to 2^-10 (1e-3) of the segment, finer than
#: any kick's resolution that matters, at ten checks a segment (~4 ms on PyBullet).
BOUNDARY_BISECTIONS = 10
#: Feasible candidates (least J first) from which a segment to an infeasible optimum is bisected.
BOUNDARY_ANCHORS = 3
#: The compass search that refines the best boundary point (:meth:`GPForward._compass`): its first and
#: last step (normalised h, the box's range 1) and its most rounds. Only points that lower J are checked,
#: best first, and the check stops at the first feasible one.
COMPASS_STEP = 0.1
COMPASS_MIN_STEP = 2.0 ** -10
COMPASS_ROUNDS = 40

#: How near (normalised h, the box's range 1) a component of the solve's answer must be to an end of the box
#: to count as held by it (``info["at_bound"]``). The projected Newton steps clip onto the box, so an answer
#: the box holds lies on it exactly; an interior optimum this near the end is the same kick to any purpose.
AT_BOUND = 1e-9

#: Options of the projected Newton method of :meth:`GPForward.solve` (:func:`~kickctl.learning.gp.optim.box_newton`).
NEWTON_OPTIONS = {"maxiter": 100, "xtol": 1e-10, "halvings": 20, "max_step": 0.25, "floor": 1e-6, "near": 1e-4}

#: Weight ``rho`` of the solve's regulariser ``rho * ||h - h_start||^2`` (normalised h; J is divided by the
#: outputs' total variance, so it is dimensionless). With more h components than outcomes the minimum of J
#: is a valley along which J is flat to rounding; the regulariser makes each start's minimiser unique (the
#: point of the valley nearest where the start began), so rounding (another BLAS, a batch of conditions
#: instead of one) no longer moves where a start stops. Along the valley J's curvature is then at least
#: 2 rho; the variance's gradient carries rounding errors of up to ~1e-13 (K^-1 k is large where the noise
#: is small), so the end point moves by < 1e-10 (measured: batch vs one condition at a time, 2e-10 at 1e-3,
#: 4e-9 at 1e-4, 1e-8 at 1e-5). Off the valley the pull moves h by about rho |h - h_start| / (J's curvature
#: there), and :data:`PROXIMAL_ROUNDS` re-anchor it where the last round ended, which shrinks that pull by
#: rho / (rho + curvature) per round.
REGULARISER = 1e-3
#: Proximal-point rounds of the solve (Rockafellar 1976): the regulariser re-anchored at the last end point.
PROXIMAL_ROUNDS = 2
#: Whether :meth:`GPForward.solve` runs its proximal rounds compiled (:func:`kickctl.learning.gp.compiled.
#: proximal_newton`) or in numpy (:func:`~kickctl.learning.gp.optim.box_newton` on
#: :meth:`~kickctl.learning.gp.posterior._Stack.objective`, the reference): the same steps, to rounding.
COMPILED_SOLVE = True
