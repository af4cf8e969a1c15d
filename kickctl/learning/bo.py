"""Contextual Bayesian optimisation in BoTorch: the ``learner: {kind: botorch}`` peer.

The forward map (x0 projection, h) -> xf projection is modelled by one
``SingleTaskGP`` per outcome component (BoTorch's defaults: an RBF kernel with
one length scale per input and the dimension-scaled log-normal length-scale
prior, a constant mean, Gaussian noise, outcomes standardised by
``Standardize``), collected in a ``ModelListGP``; each is fitted by
``fit_gpytorch_mll`` (L-BFGS-B on its exact marginal log likelihood). For a goal
(context x0, wanted outcome t) the kick maximises an acquisition on the
composite objective ``g(y) = -||y - t||`` of the modelled outcome ``y = f(x0,
h)`` (composite Bayesian optimisation: the distance is taken inside the
Monte-Carlo acquisition, on posterior samples of ``f``; Astudillo & Frazier,
ICML 2019) with the context held fixed (``optimize_acqf(...,
fixed_features={i: x0_i})``):

* ``qlognei``: ``qLogNoisyExpectedImprovement`` with a ``GenericMCObjective``;
  its baseline is every distinct stored h *at this context* (the improvement is
  over what the kicks tried so far would achieve here), pruned by BoTorch;
* ``qucb``: ``qUpperConfidenceBound`` (``beta``) on the same objective;
* ``posterior-mean``: ``qSimpleRegret``, the posterior expectation of the
  objective (no exploration bonus).

Posterior samples are quasi-Monte-Carlo (``SobolQMCNormalSampler``,
``mc_samples`` of them). The restarts of the acquisition's L-BFGS-B are the
``num_restarts`` best of ``raw_samples`` Sobol points of the h box and every
distinct stored h (clipped into the box), screened by the acquisition in one
batched call (as ``optimize_acqf``'s own initialisation, but keeping the best
rather than a Boltzmann draw, and with the stored kicks among the candidates, as
the GP forward model's solve starts from them).

What is normalised
------------------
The caller normalises the inputs (x0 by its ranges, h by its box: the same
inputs as :class:`~kickctl.learning.gp.GPForward`'s); outcomes stay in physical
units (``Standardize`` is the model's, and the posterior is in outcome units).

Refit schedule and reproducibility
----------------------------------
Hyper-parameters are fitted at the sizes :func:`~kickctl.learning.gp.refit_sizes`
gives (``refit_start``, ``refit_growth``), each time from BoTorch's initial
values on the first ``s`` experiences (below ``refit_start`` the initial values
are used unfitted, as the GP forward model does); between two refit sizes the model is the posterior of all N experiences under
the kernel fitted at ``s = last refit size <= N``. The torch random numbers of a
fit (``fit_gpytorch_mll`` redraws from the priors when an optimisation fails)
come from ``torch.manual_seed`` with a seed drawn from
``numpy.random.default_rng([seed, s])``, those of a solve (the Sobol candidates,
the QMC sampler, BoTorch's baseline pruning) from a seed drawn from the
Generator the caller passes, all inside ``torch.random.fork_rng`` (the
process's torch generator is left as it was). So:

    the model for N experiences is a pure function of (seed, first s
    experiences, all N), and a solve of (model, goal, box, the Generator's state),

and a model rebuilt from the first t records of a log predicts what the live
model did after t trials, bit for bit (tested). Everything is float64, and
torch runs on one thread (set when the first model is made: the GP matrices
are small, results then do not depend on the machine's core count, and two
cores are shared by every worker here).

BoTorch and torch are the ``bo`` extra; this module imports them when it is
imported (:func:`kickctl.learning.learners.check_available` tells beforehand).
"""

from __future__ import annotations

import math
import warnings
from contextlib import contextmanager

import numpy as np
import torch
from botorch.acquisition import qLogNoisyExpectedImprovement, qSimpleRegret, qUpperConfidenceBound
from botorch.acquisition.objective import GenericMCObjective
from botorch.exceptions.warnings import BotorchWarning, InputDataWarning, OptimizationWarning
from botorch.fit import fit_gpytorch_mll
from botorch.models import ModelListGP, SingleTaskGP
from botorch.models.transforms.outcome import Standardize
from botorch.optim import optimize_acqf
from botorch.sampling import SobolQMCNormalSampler
from botorch.utils.sampling import draw_sobol_samples
from gpytorch.mlls import ExactMarginalLogLikelihood

from kickctl.learning.gp import last_refit_size
from kickctl.learning.params import ACQUISITIONS, BoTorchParams

__all__ = ["BoTorchForward", "ACQUISITIONS"]

_BO = BoTorchParams()
DTYPE = torch.float64
#: The keys of a fitted SingleTaskGP's state carried to the posterior of more data (the outcome
#: transform is the new data's own standardisation).
_CARRIED = ("likelihood.", "mean_module.", "covar_module.")
#: Options of the acquisition's L-BFGS-B (all restarts in one batched run): at most 60 iterations. BoTorch's
#: default (200) let a flat acquisition near a reached target (a tight tolerance) take 250 evaluations,
#: 5 s a solve; the kick then moved by less than the tracker's noise.
ACQF_OPTIONS = {"maxiter": 60}


@contextmanager
def _quiet():
    """BoTorch's warnings about inputs outside the unit cube (a later stage's corrections are centred on
    0), about fits that stopped early (it retries them itself) and its numerical notes, silenced."""
    with warnings.catch_warnings():
        for category in (InputDataWarning, OptimizationWarning, BotorchWarning, RuntimeWarning):
            warnings.simplefilter("ignore", category)
        warnings.filterwarnings("ignore", module=r"(botorch|gpytorch|linear_operator)\.")
        yield


@contextmanager
def _seeded(seed: int):
    """Torch's global generator seeded with ``seed`` inside, restored after."""
    with torch.random.fork_rng():
        torch.manual_seed(int(seed))
        yield


def _seed_of(rng: np.random.Generator) -> int:
    return int(rng.integers(2**31 - 1))


class BoTorchForward:
    """A ``ModelListGP`` forward model (x0 projection, h) -> xf projection, and h for a goal by an acquisition.

    Parameters
    ----------
    acquisition : {"qlognei", "qucb", "posterior-mean"}
    beta : float
        qUCB's exploration weight.
    num_restarts, raw_samples, mc_samples : int
        Of the acquisition's optimisation (module docstring).
    refit_start, refit_growth : int, float
        The hyper-parameter refit schedule.
    seed : int
        Seed of the fits' torch random numbers (with the refit size).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> H = rng.random((30, 2))
    >>> model = BoTorchForward(seed=1).fit(np.empty((30, 0)), H, H @ [[1.0, 0.5], [0.0, 1.0]])
    >>> h, info = model.solve([], [0.6, 0.8], [0, 0], [1, 1], rng=np.random.default_rng(2))
    >>> bool(info["residual"] < 0.05)
    True
    """

    def __init__(self, *, acquisition: str = _BO.acquisition, beta: float = _BO.beta,
                 num_restarts: int = _BO.num_restarts, raw_samples: int = _BO.raw_samples,
                 mc_samples: int = _BO.mc_samples, refit_start: int = _BO.refit_start,
                 refit_growth: float = _BO.refit_growth, seed: int = 0):
        if acquisition not in ACQUISITIONS:
            raise ValueError(f"acquisition must be one of {ACQUISITIONS} (got {acquisition!r})")
        for name, v, least in (("num_restarts", num_restarts, 1), ("raw_samples", raw_samples, 1),
                               ("mc_samples", mc_samples, 1), ("refit_start", refit_start, 1)):
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise ValueError(f"{name} must be a whole number >= {least} (got {v!r})")
        if not (math.isfinite(beta) and beta > 0):
            raise ValueError(f"beta must be a finite number > 0 (got {beta!r})")
        if not (math.isfinite(refit_growth) and refit_growth > 1):
            raise ValueError(f"refit_growth must be a number > 1 (got {refit_growth!r})")
        self.acquisition, self.beta = acquisition, float(beta)
        self.num_restarts, self.raw_samples, self.mc_samples = num_restarts, raw_samples, mc_samples
        self.refit_start, self.refit_growth = refit_start, float(refit_growth)
        self.seed = int(seed)
        self._fits: dict[tuple[int, bytes], list[dict]] = {}  # (size, hash of the data) -> fitted states
        self._model: ModelListGP | None = None
        self._dims: tuple[int, int, int] | None = None
        self.fits = 0  #: hyper-parameter fits run by this instance
        torch.set_num_threads(1)

    # -- the model -----------------------------------------------------------
    def refit_size(self, n: int) -> int | None:
        """The data size whose fitted hyper-parameters the model for ``n`` experiences uses (None below
        ``refit_start``: BoTorch's initial values)."""
        return last_refit_size(n, start=self.refit_start, growth=self.refit_growth)

    def _states(self, Z: torch.Tensor, Y: torch.Tensor, s: int | None) -> list[dict | None]:
        if s is None:
            return [None] * Y.shape[1]
        key = (s, Z[:s].numpy().tobytes() + Y[:s].numpy().tobytes())
        states = self._fits.get(key)
        if states is None:
            states = []
            with _quiet(), _seeded(_seed_of(np.random.default_rng([self.seed, s]))):
                for j in range(Y.shape[1]):
                    gp = SingleTaskGP(Z[:s], Y[:s, j:j + 1], outcome_transform=Standardize(m=1))
                    fit_gpytorch_mll(ExactMarginalLogLikelihood(gp.likelihood, gp))
                    states.append({k: v.detach().clone() for k, v in gp.state_dict().items() if k.startswith(_CARRIED)})
            self.fits += 1
            self._fits = {k: v for k, v in self._fits.items() if k[0] == s} | {key: states}  # the last size's kept
        return states

    def fit(self, X0, H, XF) -> "BoTorchForward":
        """The model for the experiences ``(X0[i], H[i]) -> XF[i]``, in this order (inputs normalised,
        outcomes in their units)."""
        H = np.asarray(H, float)
        X0 = np.asarray(X0, float).reshape(len(H), -1)
        XF = np.asarray(XF, float).reshape(len(H), -1)
        if len(H) == 0:
            raise ValueError("BoTorchForward needs at least one experience to fit (got none)")
        if not (np.isfinite(X0).all() and np.isfinite(H).all() and np.isfinite(XF).all()):
            raise ValueError("BoTorchForward's experiences must be finite")
        Z = torch.tensor(np.concatenate([X0, H], axis=1), dtype=DTYPE)
        Y = torch.tensor(XF, dtype=DTYPE)
        states = self._states(Z, Y, self.refit_size(len(H)))
        models = []
        with _quiet():
            for j, state in enumerate(states):
                gp = SingleTaskGP(Z, Y[:, j:j + 1], outcome_transform=Standardize(m=1))
                if state is not None:
                    gp.load_state_dict(state, strict=False)
                models.append(gp)
            self._model = ModelListGP(*models).eval()
        self._dims = (X0.shape[1], H.shape[1], XF.shape[1])
        first = np.sort(np.unique(H, axis=0, return_index=True)[1])
        self._distinct_h = H[first]
        return self

    def _check_fitted(self) -> tuple[int, int, int]:
        if self._dims is None:
            raise RuntimeError("BoTorchForward is not fitted yet: call fit(X0, H, XF) first")
        return self._dims

    def predict(self, x0_u, h) -> tuple[np.ndarray, dict]:
        """Posterior mean of the outcome of ``h`` at ``x0_u``; ``info``: ``std`` (latent, per output)."""
        d0, dh, _ = self._check_fitted()
        z = torch.tensor(np.concatenate([np.asarray(x0_u, float).reshape(d0), np.asarray(h, float).reshape(dh)]),
                         dtype=DTYPE)[None, :]
        with _quiet(), torch.no_grad():
            post = self._model.posterior(z)
            mean, var = post.mean[0].numpy().copy(), post.variance[0].clamp_min(0).numpy().copy()
        std = np.sqrt(var)
        return mean, {"std": std, "predicted_error": float(np.linalg.norm(std))}

    # -- the kick for a goal ---------------------------------------------------
    def _acquisition(self, target: torch.Tensor, baseline: torch.Tensor, seed: int):
        objective = GenericMCObjective(lambda Y, X=None: -torch.linalg.vector_norm(Y - target, dim=-1))
        sampler = SobolQMCNormalSampler(sample_shape=torch.Size([self.mc_samples]), seed=seed)
        if self.acquisition == "qlognei":
            return qLogNoisyExpectedImprovement(self._model, baseline, sampler=sampler, objective=objective,
                                                prune_baseline=True, cache_root=False)
        if self.acquisition == "qucb":
            return qUpperConfidenceBound(self._model, self.beta, sampler=sampler, objective=objective)
        return qSimpleRegret(self._model, sampler=sampler, objective=objective)

    def solve(self, x0_u, target, h_low, h_high, *, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
        """The h in the box ``[h_low, h_high]`` (normalised) that maximises the acquisition for the goal
        ``(x0_u, target)``.

        Returns
        -------
        h : ndarray, shape (dh,)
        info : dict
            ``predicted`` (posterior mean outcome at h), ``std`` (its latent standard deviation),
            ``residual`` (``||predicted - target||``), ``predicted_error`` (``sqrt(residual^2 +
            ||std||^2)``, the expected outcome error), ``acquisition`` (its name) and ``value``
            (its value at h), ``starts`` (candidates screened).
        """
        d0, dh, p = self._check_fitted()
        x0_u = np.asarray(x0_u, float).reshape(d0)
        t = np.asarray(target, float).reshape(p)
        low, high = np.asarray(h_low, float).reshape(dh), np.asarray(h_high, float).reshape(dh)
        if (low > high).any():
            raise ValueError(f"h_low must not exceed h_high (got {low.tolist()} and {high.tolist()})")
        seed = _seed_of(rng)
        x0_t = torch.tensor(x0_u, dtype=DTYPE)
        bounds = torch.tensor(np.stack([np.concatenate([x0_u, low]), np.concatenate([x0_u, high])]), dtype=DTYPE)
        stored = torch.tensor(np.clip(self._distinct_h, low, high), dtype=DTYPE)
        at_context = torch.cat([x0_t.expand(len(stored), d0), stored], dim=1)
        with _quiet(), _seeded(seed):
            acqf = self._acquisition(torch.tensor(t, dtype=DTYPE), at_context, seed)
            free = low < high
            if free.any():
                sobol = draw_sobol_samples(bounds[:, d0:][:, torch.as_tensor(free)], n=self.raw_samples, q=1,
                                           seed=seed)[:, 0, :]
                raw = torch.tensor(np.broadcast_to(np.concatenate([x0_u, low]), (self.raw_samples, d0 + dh)).copy(),
                                   dtype=DTYPE)
                raw[:, d0:][:, torch.as_tensor(free)] = sobol
                candidates = torch.cat([raw, at_context])
            else:
                candidates = at_context[:1]
            with torch.no_grad():
                values = torch.cat([acqf(c[:, None, :]) for c in candidates.split(512)])
            k = min(self.num_restarts, len(candidates))
            best = torch.argsort(values, descending=True, stable=True)[:k]
            # x0 is held, and so is a degenerate side of the box
            fixed = {i: float(x0_u[i]) for i in range(d0)} | {d0 + i: float(low[i]) for i in range(dh) if not free[i]}
            if free.any():
                X, value = optimize_acqf(acqf, bounds, q=1, num_restarts=k, fixed_features=fixed or None,
                                         batch_initial_conditions=candidates[best][:, None, :],
                                         options=ACQF_OPTIONS, retry_on_optimization_warning=False)
            else:
                X, value = candidates[:1], values[:1]
        h = np.clip(X.reshape(-1)[d0:].detach().numpy().astype(float), low, high)
        xf, info = self.predict(x0_u, h)
        residual = float(np.linalg.norm(xf - t))
        return h, {"predicted": xf, "std": info["std"], "residual": residual,
                   "predicted_error": math.hypot(residual, info["predicted_error"]),
                   "acquisition": self.acquisition, "value": float(np.asarray(value.detach()).reshape(-1)[0]),
                   "starts": int(len(candidates))}
