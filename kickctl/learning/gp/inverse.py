"""The Gaussian-process inverse model: a stage's input u -> its h components, as LWR maps them."""

from __future__ import annotations

import numpy as np

from kickctl.learning.gp._scheduled import _matrix, _Model, _vector

__all__ = ["GPInverse"]


class GPInverse(_Model):
    """Gaussian-process inverse model: normalised stage input ``u`` -> the stage's h components.

    Parameters
    ----------
    n_restarts_optimizer : int, default 1
        Random restarts of the first hyper-parameter optimisation (besides the
        one from the initial kernel): a guard against a poor local optimum.
    refit_start, refit_growth : int, float, default 8, 1.25
        The refit schedule (:func:`~kickctl.learning.gp.refit_sizes`,
        :mod:`kickctl.learning.gp.schedule`).
    outputs : {"separate", "shared"}, default "separate"
        One GP per output component, or one GP with a shared kernel.
    seed : int, numpy.random.SeedSequence or numpy.random.Generator, default 0
        Source of the optimiser's restarts (a Generator gives one draw, at
        construction). A model rebuilt from a log must get the same seed.
    cache : kickctl.learning.gp.likelihood.RefitCache, optional
        Where optimised hyper-parameters are kept by data prefix (default the
        process's, :data:`~kickctl.learning.gp.likelihood.REFITS`). It changes
        no result, only which refits are run again.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> U = rng.random((30, 2))
    >>> model = GPInverse(seed=1).fit(U, U @ [[1.0, 0.0], [2.0, -1.0]])
    >>> h, info = model.predict([0.5, 0.5])
    >>> np.round(h, 3).tolist(), sorted(info)
    ([1.5, -0.5], ['fitted_at', 'n', 'predicted_error', 'std'])
    """

    def fit(self, U, H, carried: int = 0) -> GPInverse:
        """The model for the experiences ``(U[i], H[i])``, in this order.

        Parameters
        ----------
        U : array_like, shape (n, d)
            Normalised stage inputs.
        H : array_like, shape (n, p)
            The stage's h components.
        carried : int, default 0
            How many of the first experiences come from another run (:func:`~kickctl.learning.gp.carried_refit_sizes`).

        Returns
        -------
        self

        Raises
        ------
        ValueError
            If there is no experience, the shapes disagree or a value is not finite.
        """
        U = _matrix("U", U)
        H = _matrix("H", H, n=len(U))
        if len(U) == 0:
            raise ValueError("GPInverse needs at least one experience to fit (got none)")
        self._gp.fit(U, H, carried)
        self._dims = (U.shape[1], H.shape[1])
        return self

    def predict(self, u) -> tuple[np.ndarray, dict]:
        """Posterior mean of h at ``u``, with its uncertainty.

        Parameters
        ----------
        u : array_like, shape (d,)
            One normalised stage input.

        Returns
        -------
        h : ndarray, shape (p,)
        info : dict
            ``std`` (latent posterior standard deviation per output, output
            units), ``predicted_error`` (root-sum-square of ``std`` over the
            outputs' prior standard deviations, dimensionless), ``n`` (data
            size) and ``fitted_at`` (data size of the last hyper-parameter
            optimisation, None before the first).
        """
        if self._dims is None:
            raise RuntimeError("GPInverse is not fitted yet: call fit(U, H) first")
        u = _vector("u", u, self._dims[0])
        mean, var = self._gp.evaluate(u[None, :])
        std = np.sqrt(var[0])
        return mean[0], {"std": std, "predicted_error": float(np.linalg.norm(std / self._gp.prior_std())),
                         "n": self._gp.n, "fitted_at": self._gp.fitted_at}
