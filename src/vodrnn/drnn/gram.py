"""Weighted Gram products of a row-wise Kronecker product, without forming its square.

The first-layer block of the DRNN's Jacobian has rows ``z_m = s_m (x) x_m`` (``s_m``:
the H sigmoid slopes of sample m, ``x_m``: its D inputs with a trailing 1), so

    Z^T diag(d) Z [(h, i), (g, j)] = sum_m d_m s_mh s_mg x_mi x_mj,

which is symmetric in (h, g) and in (i, j) separately.  With ``p_m`` the H(H+1)/2
products ``s_mh s_mg`` (h <= g) and ``q_m`` the D(D+1)/2 products ``d_m x_mi x_mj``
(i <= j), every entry of it is an entry of ``sum_m q_m p_m^T``: one matrix product
of (D(D+1)/2, M) by (M, H(H+1)/2).  For the 11-30-3 network that is 36,270
multiply-adds a sample instead of the 64,980 of the symmetric product ``Z^T Z``
(syrk), and a general product runs closer to the machine's peak than syrk.

The samples are taken in chunks so that the pair products of a chunk stay in the
processor cache between being built and being multiplied.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray
from scipy.linalg import blas

FloatArray = NDArray[np.float64]
#: samples per chunk, measured: on the 2-core machine (1 MB of L2 a core) 256 was 8-15 % faster
#: than 1024, and 128 and 512 lay between (a chunk's pair products are 465 x 256 doubles, 0.95 MB)
CHUNK = 256


def pair_products(V: FloatArray, out: FloatArray | None = None) -> FloatArray:
    """Products of the rows of V (n, c) over the unordered pairs, (n(n+1)/2, c).

    The pairs come in the order of :func:`pairs` (cyclic offsets: offset k pairs
    row i with row (i + k) mod n, so that each offset is one vectorised product).
    ``out``, if given, must be C-contiguous.
    """
    n, c = V.shape
    half = (n + 1) // 2  # offsets 0 .. half-1 pair every row; an even n adds offset n/2 for half the rows
    out = np.empty((n * (n + 1) // 2, c)) if out is None else out
    if n == 0:
        return out
    V2 = np.concatenate([V, V[:half]])
    shifted = sliding_window_view(V2, n, axis=0)[:half].transpose(0, 2, 1)  # [k, i] = V[(i + k) mod n]
    np.multiply(V[None], shifted, out=out[:half * n].reshape(half, n, c))
    if n % 2 == 0:
        np.multiply(V[:n // 2], V[n // 2:], out=out[half * n:])
    return out


@lru_cache(maxsize=16)
def pairs(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The pairs (i, j) of :func:`pair_products`, in its row order: two (n(n+1)/2,) arrays."""
    half = (n + 1) // 2
    offset = np.repeat(np.arange(half), n)
    first = np.tile(np.arange(n), half)
    if n % 2 == 0:
        offset = np.concatenate([offset, np.full(n // 2, n // 2)])
        first = np.concatenate([first, np.arange(n // 2)])
    second = (first + offset) % n
    first.setflags(write=False)
    second.setflags(write=False)
    return first, second


@lru_cache(maxsize=16)
def _gram_gather(n_s: int, n_x: int) -> NDArray[np.intp]:
    """Flat positions in ``Q P^T`` (n_x pairs, n_s pairs) of the Gram entries [(h, i), (g, j)]."""
    index = []
    for n in (n_s, n_x):
        i, j = pairs(n)
        where = np.empty((n, n), dtype=np.intp)
        where[i, j] = where[j, i] = np.arange(len(i))
        index.append(where)
    ps, px = index
    flat = px[None, :, None, :] * len(pairs(n_s)[0]) + ps[:, None, :, None]
    flat = flat.reshape(n_s * n_x, n_s * n_x)
    flat.setflags(write=False)
    return flat


class KronGram:
    """``Z^T diag(d) Z`` and ``Z^T diag(d) B^T`` for the rows ``Z[m] = S[:, m] (x) X[:, m]``, X and d fixed.

    The pair products of X (with the weights folded in) do not change while a network
    is trained, so they are built once, chunk by chunk; each call builds the pair
    products of S and accumulates the chunks' products in place (BLAS ``beta = 1``).

    Parameters
    ----------
    X : (D, M) second factor (the inputs with a trailing row of ones).
    weights : (M,) non-negative sample weights d, or None for all ones.
    """

    def __init__(self, X: FloatArray, weights: FloatArray | None = None) -> None:
        self._X, self._weights = X, weights
        Q = pair_products(X if weights is None else X * np.sqrt(weights))  # d_m x_mi x_mj
        self._Q = [np.ascontiguousarray(Q[:, start:start + CHUNK]) for start in range(0, X.shape[1], CHUNK)]

    def __call__(self, S: FloatArray, B: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The Gram and cross products for the first factor S.

        Parameters
        ----------
        S : (H, M) first factor, one column a sample (the sigmoid slopes).
        B : (K, M) right-hand side of the cross product, one column a sample.

        Returns
        -------
        gram : (H D, H D), rows and columns ordered (h, i) -> h D + i.
        cross : (H D, K).
        """
        X = self._X
        (n_s, m), n_x = S.shape, len(X)
        if m != X.shape[1] or B.shape[1] != m:
            raise ValueError(f"KronGram: {X.shape[1]} samples, given S with {m} and B with {B.shape[1]}")
        B = B if self._weights is None else B * self._weights
        n_p = n_s * (n_s + 1) // 2
        # Fortran-ordered transposes, so that BLAS accumulates into them without copies
        GT = np.zeros((n_p, n_x * (n_x + 1) // 2), order="F")
        CT = np.zeros((len(B), n_s * n_x), order="F")
        P_buf, Z_buf = np.empty(n_p * CHUNK), np.empty(n_s * n_x * CHUNK)
        for Q, start in zip(self._Q, range(0, m, CHUNK)):
            c = Q.shape[1]
            cols = slice(start, start + c)
            P = pair_products(S[:, cols], P_buf[:n_p * c].reshape(n_p, c))
            GT = blas.dgemm(1.0, P.T, Q.T, beta=1.0, c=GT, trans_a=1, overwrite_c=1)  # GT itself (F-ordered)
            Z = Z_buf[:n_s * n_x * c].reshape(n_s, n_x, c)
            np.multiply(S[:, None, cols], X[None, :, cols], out=Z)
            CT = blas.dgemm(1.0, np.ascontiguousarray(B[:, cols]).T, Z.reshape(n_s * n_x, c).T, beta=1.0, c=CT,
                            trans_a=1, overwrite_c=1)
        return np.take(GT.T, _gram_gather(n_s, n_x)), CT.T
