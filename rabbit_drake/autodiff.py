"""Small helpers for code that runs on floats and on Drake's AutoDiffXd.

Object arrays of AutoDiffXd are slow under numpy's generic arithmetic, so the
linear maps that the zero dynamics applies many times go through the value
and gradient arrays instead (`matmul`).
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from scipy.linalg import lapack


def is_autodiff(*arrays) -> bool:
    return any(isinstance(a, AutoDiffXd) or np.asarray(a).dtype == object for a in arrays)


def as_autodiff(x) -> np.ndarray:
    x = np.asarray(x)
    return np.array(
        [v if isinstance(v, AutoDiffXd) else AutoDiffXd(float(v)) for v in x.reshape(-1)]
    ).reshape(x.shape)


def value(x):
    """The float value of a scalar or array of floats or AutoDiffXd."""
    if isinstance(x, AutoDiffXd):
        return x.value()
    x = np.asarray(x)
    if x.dtype != object:
        return x
    return ExtractValue(as_autodiff(x).reshape(-1)).reshape(x.shape)


def split(x) -> tuple[np.ndarray, np.ndarray]:
    """(value, gradient) of an AutoDiffXd array; the gradient has the derivative axis last."""
    x = np.asarray(x)
    flat = x.reshape(-1)
    try:  # an array of AutoDiffXd (what Drake returns) converts at once
        grad = ExtractGradient(flat)
    except TypeError:  # floats among them
        flat = as_autodiff(flat)
        grad = ExtractGradient(flat)
    return ExtractValue(flat).reshape(x.shape), grad.reshape(x.shape + (grad.shape[1],))


def join(val: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """An AutoDiffXd array from its value and gradient (derivative axis last)."""
    val = np.asarray(val, dtype=float)
    nd = grad.shape[-1]
    return InitializeAutoDiff(val.reshape(-1), grad.reshape(val.size, nd)).reshape(val.shape)


def matmul(A, B):
    """A @ B where at most one side holds AutoDiffXd (for 1-D or 2-D operands)."""
    ad_a, ad_b = is_autodiff(A), is_autodiff(B)
    if not (ad_a or ad_b):
        return np.asarray(A) @ np.asarray(B)
    if ad_a and ad_b:
        return np.asarray(A) @ np.asarray(B)
    if ad_b:
        val, grad = split(B)
        A = np.asarray(A, dtype=float)
        g = np.moveaxis(A @ np.moveaxis(grad, -1, 0), 0, -1) if B.ndim > 1 else A @ grad
        return join(A @ val, g)
    val, grad = split(A)
    B = np.asarray(B, dtype=float)
    return join(val @ B, np.moveaxis(np.moveaxis(grad, -1, 0) @ B, 0, -1))


def powers(s, n: int) -> np.ndarray:
    """(1, s, s^2, ..., s^(n-1)) for an AutoDiffXd s, by products: AutoDiffXd's pow gives s^0 the
    derivative 0 s^-1, NaN at s = 0 (where every step starts)."""
    out = [AutoDiffXd(1.0)] * n
    for k in range(1, n):
        out[k] = out[k - 1] * s
    return np.array(out)


def solve(A, B, left=None):
    """A^-1 B where A and/or B hold AutoDiffXd (B 1-D or 2-D), or L A^-1 B for a float matrix `left` L:
    the value by LAPACK (LU), the gradient from the same factors by dX = A^-1 (dB - dA X), for every
    derivative direction at once.

    Elimination on object arrays would cost a Python operation per scalar product; this costs the
    gradient extractions, one LU factorisation and two small products. The gradient's products are
    numpy's own loops (einsum), not BLAS: OpenBLAS runs a triangular solve with many right-hand sides
    on threads, and on a loaded machine that made one 5 x 5 solve with 50 columns cost 15 ms instead
    of 60 us. Raises numpy.linalg.LinAlgError for a singular A. Floats on both sides: numpy's solve.
    """
    A, B = np.asarray(A), np.asarray(B)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or B.ndim not in (1, 2) or B.shape[0] != A.shape[0]:
        raise ValueError(f"solve needs a square A and a B with as many rows, got {A.shape} and {B.shape}")
    a_ad, b_ad = is_autodiff(A), is_autodiff(B)
    if not (a_ad or b_ad):
        X = np.linalg.solve(A, B)
        return X if left is None else np.asarray(left) @ X
    a_val, a_grad = split(A) if a_ad else (A.astype(float), None)
    b_val, b_grad = split(B) if b_ad else (B.astype(float), None)
    lu, piv, info = lapack.dgetrf(a_val)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular matrix (LAPACK info {info})")
    A_inv, info = lapack.dgetri(lu, piv)
    X = np.einsum("ij,j...->i...", A_inv, b_val)
    nd = (a_grad if a_grad is not None else b_grad).shape[-1]
    # dB - dA X, the derivative axis last.
    rhs = np.zeros(B.shape + (nd,)) if b_grad is None else b_grad
    if rhs.shape[-1] != nd:
        raise ValueError(f"A and B have different numbers of derivatives ({nd} and {rhs.shape[-1]})")
    if a_grad is not None:
        rhs = rhs - np.einsum("ikd,k...->i...d", a_grad, X)
    if left is not None:
        A_inv = np.asarray(left, dtype=float) @ A_inv
        X = np.einsum("ij,j...->i...", A_inv, b_val)
    return join(X, np.einsum("ij,j...->i...", A_inv, rhs))
