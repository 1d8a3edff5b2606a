"""Uniform B-spline basis of order 3 or 4, evaluated with the tensor-product structure.

A uniform knot vector ``t_0 < t_1 < ... < t_{n+K-1}`` with spacing ``h`` carries
``n`` basis functions ``N_0 .. N_{n-1}`` of order ``K`` (degree ``K - 1``).  On the
*domain* ``[t_{K-1}, t_n]`` exactly ``K`` of them are non-zero at every point and
they sum to one.  In knot units ``u = (x - t_0) / h`` a point of the domain lies in
the knot interval ``i = floor(u)`` (``K - 1 <= i <= n - 1``); the non-zero functions
there are ``N_{i-K+1} .. N_i`` and their values are fixed polynomials of the local
parameter ``u - i`` (the rows of :data:`UNIFORM_BASIS`).

Everything here works on plain arrays and is shared by the curve object, the
fitting methods and the measures.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse

__all__ = [
    "SUPPORTED_ORDERS",
    "UNIFORM_BASIS",
    "local_basis",
    "knot_spans",
    "collocation_matrix",
    "collocation_array",
    "greville_abscissae",
    "uniform_knots",
    "gram_matrix",
]

SUPPORTED_ORDERS = (3, 4)

#: ``UNIFORM_BASIS[K][p, j]`` is the coefficient of ``tau**p`` in the value of the
#: ``j``-th non-zero basis function (``N_{i-K+1+j}``) at local parameter ``tau``.
UNIFORM_BASIS = {
    3: np.array([[0.5, 0.5, 0.0], [-1.0, 1.0, 0.0], [0.5, -1.0, 0.5]]),
    4: np.array(
        [[1.0, 4.0, 1.0, 0.0], [-3.0, 0.0, 3.0, 0.0], [3.0, -6.0, 3.0, 0.0], [-1.0, 3.0, -3.0, 1.0]]
    )
    / 6.0,
}


def uniform_knots(lower: float, upper: float, count: int, order: int) -> np.ndarray:
    """Uniform knots whose domain ``[t_{K-1}, t_n]`` is ``[lower, upper]``.

    Parameters
    ----------
    lower, upper : float
        Ends of the domain.
    count : int
        Number of basis functions ``n`` (so ``n + order`` knots).
    order : int
        B-spline order ``K``.

    Returns
    -------
    numpy.ndarray
        The ``n + K`` knots.

    Examples
    --------
    >>> uniform_knots(0.0, 1.0, 4, 3)
    array([-1. , -0.5,  0. ,  0.5,  1. ,  1.5,  2. ])
    """
    intervals = count - order + 1
    h = (upper - lower) / intervals
    return lower + h * (np.arange(count + order, dtype=float) - (order - 1))


def knot_spans(
    x: np.ndarray, origin: float, spacing: float, count: int, order: int
) -> tuple[np.ndarray, np.ndarray]:
    """First non-zero basis index and local parameter of each abscissa.

    Points outside the domain are attributed to the nearest boundary interval,
    so the boundary polynomial pieces are extended (extrapolation).

    Returns
    -------
    first : numpy.ndarray of int
        Index ``i - K + 1`` of the first non-zero basis function.
    tau : numpy.ndarray of float
        Local parameter in the knot interval (in ``[0, 1]`` inside the domain).
    """
    u = (np.asarray(x, dtype=float) - origin) / spacing
    span = np.clip(np.floor(u), order - 1, count - 1)
    return (span - (order - 1)).astype(np.intp), u - span


def local_basis(tau: np.ndarray, order: int, derivative: int = 0) -> np.ndarray:
    """Values (or derivatives with respect to ``tau``) of the ``K`` non-zero functions.

    Parameters
    ----------
    tau : array_like
        Local parameters, any shape.
    order : int
        3 or 4.
    derivative : int
        0, 1 or 2; divide by ``h**derivative`` for derivatives in ``x``.

    Returns
    -------
    numpy.ndarray
        Shape ``tau.shape + (order,)``.

    Examples
    --------
    >>> local_basis(0.5, 3)
    array([0.125, 0.75 , 0.125])
    """
    tau = np.asarray(tau, dtype=float)
    powers = np.arange(order)
    coeff = UNIFORM_BASIS[order]
    if derivative:
        # d^k/dtau^k of tau**p = p!/(p-k)! tau**(p-k)
        factor = np.ones(order)
        for k in range(derivative):
            factor = factor * np.maximum(powers - k, 0)
        shifted = np.maximum(powers - derivative, 0)
        monomials = factor * tau[..., None] ** shifted
    else:
        monomials = tau[..., None] ** powers
    return monomials @ coeff


def _collocation_entries(x, knots, order, derivative):
    """First non-zero column, the ``K`` values of each row, and the column count."""
    x = np.asarray(x, dtype=float)
    count = knots.size - order
    spacing = (knots[-1] - knots[0]) / (knots.size - 1)
    first, tau = knot_spans(x, knots[0], spacing, count, order)
    return first, local_basis(tau, order, derivative) / spacing**derivative, count


def collocation_matrix(
    x: np.ndarray, knots: np.ndarray, order: int, derivative: int = 0
) -> scipy.sparse.csr_matrix:
    """Sparse matrix ``A[j, t] = N_t^{(derivative)}(x_j)`` on uniform knots."""
    import scipy.sparse as sp  # here: a fit need not import SciPy's sparse package

    first, values, count = _collocation_entries(x, knots, order, derivative)
    rows = np.repeat(np.arange(first.size), order)
    cols = (first[:, None] + np.arange(order)).ravel()
    return sp.csr_matrix((values.ravel(), (rows, cols)), shape=(first.size, count))


def collocation_array(
    x: np.ndarray, knots: np.ndarray, order: int, derivative: int = 0
) -> np.ndarray:
    """:func:`collocation_matrix` as a dense array (cheaper to build for short ``x``).

    Examples
    --------
    >>> knots = uniform_knots(0.0, 1.0, 4, 3)
    >>> collocation_array([0.25], knots, 3)
    array([[0.125, 0.75 , 0.125, 0.   ]])
    """
    first, values, count = _collocation_entries(x, knots, order, derivative)
    dense = np.zeros((first.size, count))
    np.put_along_axis(dense, first[:, None] + np.arange(order), values, axis=1)
    return dense


def greville_abscissae(knots: np.ndarray, order: int) -> np.ndarray:
    """Centres of the supports of the basis functions (their Greville abscissae).

    Examples
    --------
    >>> greville_abscissae(uniform_knots(0.0, 1.0, 4, 3), 3)
    array([-0.25,  0.25,  0.75,  1.25])
    """
    count = knots.size - order
    return 0.5 * (knots[:count] + knots[order:])


def gram_matrix(knots: np.ndarray, order: int, derivative: int) -> np.ndarray:
    """``G[t, t'] = integral over the domain of N_t^{(d)} N_{t'}^{(d)}``, exactly.

    Computed with Gauss–Legendre quadrature on every knot interval of the domain
    (exact for polynomial integrands of this degree).
    """
    count = knots.size - order
    spacing = (knots[-1] - knots[0]) / (knots.size - 1)
    nodes, weights = np.polynomial.legendre.leggauss(order)
    tau = 0.5 * (nodes + 1.0)
    values = local_basis(tau, order, derivative) / spacing**derivative  # (q, K)
    local = (values.T * (0.5 * spacing * weights)) @ values  # (K, K)
    gram = np.zeros((count, count))
    for first in range(count - order + 1):
        gram[first : first + order, first : first + order] += local
    return gram


#: Widest 1-D collocation matrix :func:`tensor_least_squares` solves by QR (the default
#: 17 x 17 grid): ``benchmarks/lsq_threads.py`` measured QR faster there (0.2 against
#: 0.6 ms), and the banded normal equations 10 to 70 times faster from 33 x 33 up,
#: with another process on the machine.
QR_MAX_COLUMNS = 17


def banded_least_squares(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` minimising ``||a x - b||`` for a full-rank ``a`` whose ``a^T a`` is banded.

    The normal equations ``a^T a x = a^T b`` are formed sparsely and solved by
    a banded Cholesky factorisation (LAPACK ``pbsv``).  For B-spline
    collocation matrices (``K`` non-zeros a row) the band has ``K - 1``
    diagonals each side, so no step calls multithreaded BLAS: QR of the same
    matrices (``numpy.linalg.qr``) took 26 s of a 77 s picture fit on this
    project's 2-core machine while another process ran, against
    milliseconds alone (``benchmarks/lsq_threads.py``).  B-spline collocation on
    points that cover every basis function's support is well conditioned, so
    squaring its condition number costs nothing measurable.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.random.default_rng(0).random((9, 4))
    >>> x = np.arange(4.0)
    >>> bool(np.allclose(banded_least_squares(a, a @ x), x))
    True
    """
    from scipy.linalg import solveh_banded

    a = np.asarray(a, dtype=float)
    rows, n = a.shape
    nonzero = a != 0.0
    first = nonzero.argmax(axis=1)
    last = n - 1 - nonzero[:, ::-1].argmax(axis=1)
    width = int(np.max(last - first, initial=0)) + 1  # non-zeros a row, at most
    cols = np.minimum(first, n - width)[:, None] + np.arange(width)  # (rows, width)
    vals = np.take_along_axis(a, cols, axis=1)
    band = np.zeros((width, n))  # the upper band of a^T a, LAPACK's layout
    for offset in range(width):
        for i in range(width - offset):
            band[width - 1 - offset] += np.bincount(
                cols[:, i + offset], weights=vals[:, i] * vals[:, i + offset], minlength=n
            )
    return solveh_banded(band, _transpose_times(cols, vals, b, n), check_finite=False)


def _transpose_times(cols: np.ndarray, vals: np.ndarray, b, n: int) -> np.ndarray:
    """``a^T b`` for the ``a`` whose row ``r`` holds ``vals[r]`` at the consecutive columns
    ``cols[r]`` (``cols[r, 0] + i``).

    Summed by runs of rows with the same first column (``numpy.add.reduceat``),
    neither through BLAS, whose threads cost more than they save on these thin
    products, nor through SciPy's sparse package, which a fit then need not import.
    """
    b = np.asarray(b, dtype=float)
    rhs = np.zeros((n, *b.shape[1:]))
    order = np.argsort(cols[:, 0], kind="stable")  # the same for every i: columns are consecutive
    first = cols[order, 0]
    starts = np.flatnonzero(np.r_[True, first[1:] != first[:-1]])
    rows = b[order]
    column = (-1, *([1] * (b.ndim - 1)))
    for i in range(cols.shape[1]):
        terms = vals[order, i].reshape(column) * rows
        rhs[first[starts] + i] += np.add.reduceat(terms, starts, axis=0)
    return rhs


def tensor_least_squares(ay: np.ndarray, ax: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Coefficients ``C`` minimising ``||A_y C A_x^T - V||`` for full-rank ``A_x``, ``A_y``.

    The design matrix of a tensor grid is ``A_y (x) A_x``, so the solution is
    two one-dimensional least-squares solves: NumPy's QR up to
    :data:`QR_MAX_COLUMNS` columns, :func:`banded_least_squares` above.
    LAPACK's QR and SVD-based ``lstsq`` call multithreaded BLAS, which on busy
    cores (a fit beside another process on two cores) was measured up to a
    hundred times slower on the larger grids; on small ones QR is the faster.

    Examples
    --------
    >>> import numpy as np
    >>> ax, ay = np.random.default_rng(0).random((2, 9, 4))
    >>> c = np.arange(16.0).reshape(4, 4)
    >>> bool(np.allclose(tensor_least_squares(ay, ax, ay @ c @ ax.T), c))
    True
    """

    def solve(a, b):
        if a.shape[1] <= QR_MAX_COLUMNS:
            q, r = np.linalg.qr(a)
            return np.linalg.solve(r, q.T @ b)
        return banded_least_squares(a, b)

    return solve(ay, solve(ax, np.asarray(values, dtype=float).T).T)
