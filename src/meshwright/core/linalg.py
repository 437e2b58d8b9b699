"""Small dense linear algebra on tall arrays of rows.

numpy hands ``@`` to OpenBLAS, whose worker threads make tall, thin products such as
``(n, 3) @ (3, 3)`` 2-5x slower on a busy 2-core machine; ``einsum`` without path optimisation
runs its own loop in the calling thread (measured: 300k points, 24 ms with ``@``, 5 ms here).
"""

from __future__ import annotations

import numpy as np


def rows_times(v: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``v @ M`` for (n, k) rows ``v`` and a small (k, m) or (k,) ``M``, without BLAS."""
    return np.einsum("ij,j->i" if M.ndim == 1 else "ij,jk->ik", v, M, optimize=False)
