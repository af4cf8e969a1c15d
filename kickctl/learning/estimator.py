"""``LocallyWeightedRegression``: the paper's regression as a scikit-learn regressor.

The estimator over :func:`kickctl.learning.lwr.local_fit`, for users and for
scikit-learn's tools (``Pipeline``, ``cross_val_score``, ``GridSearchCV``). It is
apart from :mod:`kickctl.learning.lwr` so that the learning loop, whose memory
calls ``local_fit`` directly, does not load scikit-learn (and ``lwr`` does not
import this module back); ``kickctl.LocallyWeightedRegression`` serves this class.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from kickctl.learning.index import GrowingIndex
from kickctl.learning.lwr import _DEFAULT, default_min_neighbors, local_fit
from kickctl.learning.params import LWRParams

__all__ = ["LocallyWeightedRegression"]


class LocallyWeightedRegression(RegressorMixin, BaseEstimator):
    """Locally weighted polynomial regression with PRESS-chosen neighbourhoods.

    A scikit-learn regressor over :func:`local_fit` (it works in a ``Pipeline``,
    ``cross_val_score`` and ``GridSearchCV``, and passes scikit-learn's
    ``check_estimator``): ``fit`` stores the data in a
    :class:`~kickctl.learning.index.GrowingIndex`; ``predict`` finds the
    ``max_neighbors`` nearest points of each query and fits there. X is used as
    given (no scaling): normalise it before calling, or put a scaler before it
    in a ``Pipeline``. The learning loop does not go through this class: the
    memory calls :func:`local_fit` itself.

    Parameters
    ----------
    kernel, degree, neighbors, min_neighbors, max_neighbors, ridge, selection
        As :class:`~kickctl.learning.params.LWRParams`, with its defaults
        (the regimens'), checked there at ``fit``. These defaults changed:
        ``max_neighbors`` used to grow with the number of polynomial terms and
        ``ridge`` was 0; pass ``ridge=0.0`` for the unpenalised fit.

    Attributes
    ----------
    X_ : ndarray, shape (n, d)
    Y_ : ndarray, shape (n, p) (or (n,) if fitted with 1-D y)
    index_ : GrowingIndex
    n_features_in_ : int
    n_outputs_ : int
    min_neighbors_, max_neighbors_ : int
        The resolved neighbourhood bounds (``min_neighbors_`` for the fit's
        degree, kept by its lower-degree fallbacks too).
    params_ : kickctl.learning.params.LWRParams
        The settings ``predict`` uses: the parameters at ``fit``, with
        ``min_neighbors_`` when ``neighbors`` is ``"press"``.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> X = rng.random((200, 2))
    >>> Y = np.c_[X @ [2.0, -1.0] + 0.5, np.sin(3 * X[:, 0])]
    >>> model = LocallyWeightedRegression().fit(X, Y)
    >>> y, info = model.predict([[0.4, 0.6]], return_info=True)
    >>> bool(abs(y[0, 0] - 0.7) < 1e-6), info[0]["fallback"]  # (the ridge shrinks the slopes a little)
    (True, None)
    >>> y = LocallyWeightedRegression(ridge=0.0).fit(X, Y).predict([[0.4, 0.6]])
    >>> bool(abs(y[0, 0] - 0.7) < 1e-12)
    True
    """

    def __init__(self, kernel=_DEFAULT.kernel, degree=_DEFAULT.degree, neighbors=_DEFAULT.neighbors,
                 min_neighbors=_DEFAULT.min_neighbors, max_neighbors=_DEFAULT.max_neighbors, ridge=_DEFAULT.ridge,
                 selection=_DEFAULT.selection):
        self.kernel = kernel
        self.degree = degree
        self.neighbors = neighbors
        self.min_neighbors = min_neighbors
        self.max_neighbors = max_neighbors
        self.ridge = ridge
        self.selection = selection

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True   # Y of shape (n, p): every output from one neighbourhood
        tags.target_tags.single_output = True
        return tags

    def fit(self, X, y) -> LocallyWeightedRegression:
        """Store the training data.

        Parameters
        ----------
        X : array_like, shape (n, d)
        y : array_like, shape (n, p) or (n,)

        Returns
        -------
        self : LocallyWeightedRegression
            The fitted estimator.

        Raises
        ------
        ValueError
            If there are no samples, shapes disagree, a value is not finite or
            complex, a parameter is invalid, or ``max_neighbors`` is below the
            default ``min_neighbors`` of a PRESS-chosen fit of this degree in d
            dimensions.
        TypeError
            If X is sparse (the k-d tree needs dense points).
        """
        params = LWRParams(**self.get_params())
        X, Y = validate_data(self, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
        d = X.shape[1]
        min_neighbors = default_min_neighbors(d, params.degree) if params.min_neighbors is None \
            else params.min_neighbors
        if params.neighbors == "press":
            if min_neighbors > params.max_neighbors:
                raise ValueError(f"max_neighbors ({params.max_neighbors}) is below the {min_neighbors} neighbours "
                                 f"a degree-{params.degree} fit in {d} dimension(s) needs; raise max_neighbors "
                                 "or lower the degree")
            params = replace(params, min_neighbors=min_neighbors)
        self.params_ = params
        self.min_neighbors_, self.max_neighbors_ = min_neighbors, params.max_neighbors
        self.X_ = np.array(X, dtype=float, order="C")
        self.Y_ = np.array(Y, dtype=float, order="C")
        self.n_outputs_ = 1 if self.Y_.ndim == 1 else self.Y_.shape[1]
        self.index_ = GrowingIndex(d, points=self.X_)
        return self

    def predict(self, X, return_info: bool = False):
        """Estimate outputs at query points.

        Parameters
        ----------
        X : array_like, shape (m, d)
            Query points, as many features as at ``fit`` (one point is ``[x]``).
        return_info : bool, default False
            Also return the :func:`local_fit` diagnostics of each query, with
            ``indices`` mapped to rows of the training data.

        Returns
        -------
        Y : ndarray, shape (m, p), or (m,) if fitted with 1-D y
        info : list of dict, only if ``return_info``

        Raises
        ------
        sklearn.exceptions.NotFittedError
            Before ``fit``.
        ValueError
            If X is not 2-D, is empty, holds a NaN, an inf or a complex value,
            or has another number of features than at ``fit``.
        """
        check_is_fitted(self, "index_")
        Xq = validate_data(self, X, reset=False, dtype=np.float64)
        params = self.params_
        kc = self.max_neighbors_ if params.neighbors == "press" else int(params.neighbors)
        dist, idx = self.index_.query(Xq, kc)
        out = np.empty((len(Xq),) + self.Y_.shape[1:])
        infos = []
        for row in range(len(Xq)):
            rows = idx[row]
            out[row], info = local_fit(self.X_[rows], self.Y_[rows], dist[row], Xq[row], params)
            if return_info:
                info["indices"] = rows[info["indices"]]
                infos.append(info)
        return (out, infos) if return_info else out
