"""A symmetric block-tridiagonal matrix: solves and the diagonal blocks of its inverse.

The pose block of the smoother's normal equations (each odometry factor couples consecutive
keys): a block Thomas recursion solves it in ``O(K)`` blocks, and the backward recursion
``Σ_k = C_k⁻¹ + G_k Σ_{k+1} G_kᵀ`` gives the diagonal blocks of the inverse.
"""
import numpy as np


class BlockTridiagonal(object):
    """Factorisation of a symmetric positive-definite block-tridiagonal matrix.

    ``diag`` (K, b, b) the diagonal blocks, ``upper`` (K-1, b, b) the blocks ``(k, k+1)``.
    Block Thomas (LDLᵀ): ``C_0 = A_00``, ``C_k = A_kk - A_{k-1,k}ᵀ C_{k-1}⁻¹ A_{k-1,k}``.
    """

    def __init__(self, diag, upper):
        K = len(diag)
        self.upper = upper
        self.Cinv = np.zeros_like(diag)
        C = diag[0]
        for k in range(K):
            if k > 0:
                G = self.Cinv[k - 1].dot(upper[k - 1])        # C_{k-1}⁻¹ E_{k-1}
                C = diag[k] - upper[k - 1].T.dot(G)
            ci = np.linalg.inv(C)
            self.Cinv[k] = 0.5 * (ci + ci.T)

    def solve(self, Y):
        """``A⁻¹ Y`` for ``Y`` (K, b, r)."""
        K = len(self.Cinv)
        Z = np.array(Y, dtype=float, copy=True)
        for k in range(1, K):   # forward: Y'_k = Y_k - E_{k-1}ᵀ C_{k-1}⁻¹ Y'_{k-1}
            Z[k] -= self.upper[k - 1].T.dot(self.Cinv[k - 1].dot(Z[k - 1]))
        Z[K - 1] = self.Cinv[K - 1].dot(Z[K - 1])
        for k in range(K - 2, -1, -1):
            Z[k] = self.Cinv[k].dot(Z[k] - self.upper[k].dot(Z[k + 1]))
        return Z

    def inverse_diagonal(self):
        """The diagonal blocks of ``A⁻¹`` (K, b, b)."""
        K = len(self.Cinv)
        S = np.zeros_like(self.Cinv)
        S[K - 1] = self.Cinv[K - 1]
        for k in range(K - 2, -1, -1):
            G = self.Cinv[k].dot(self.upper[k])
            S[k] = self.Cinv[k] + G.dot(S[k + 1]).dot(G.T)
        return S
