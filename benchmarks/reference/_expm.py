"""A batched matrix exponential (numpy), checked against scipy and mpmath in the self-check."""

from __future__ import annotations

import numpy as np

_PADE13 = np.array(
    [
        64764752532480000.0,
        32382376266240000.0,
        7771770303897600.0,
        1187353796428800.0,
        129060195264000.0,
        10559470521600.0,
        670442572800.0,
        33522128640.0,
        1323241920.0,
        40840800.0,
        960960.0,
        16380.0,
        182.0,
        1.0,
    ]
)
_THETA13 = 5.371920351148152


def expm_batch(M):
    """exp(M) for a batch (..., n, n): Higham's (2005) scaling and squaring with the [13/13] Pade
    approximant, the scaling chosen per matrix (the algorithm of scipy.linalg.expm for large norms,
    vectorised over the batch; checked against scipy and mpmath in --selfcheck)."""
    M = np.asarray(M, dtype=float)
    shape = M.shape
    M = M.reshape((-1,) + shape[-2:])
    norm = np.abs(M).sum(axis=-2).max(axis=-1)
    with np.errstate(divide="ignore"):
        sq = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / _THETA13))).astype(int)
    A = M / (2.0**sq)[:, None, None]
    b = _PADE13
    eye = np.broadcast_to(np.eye(shape[-1]), A.shape)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (
        A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye
    )
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    R = np.linalg.solve(V - U, V + U)
    for k in range(int(sq.max(initial=0))):
        R = np.where((k < sq)[:, None, None], R @ R, R)
    return R.reshape(shape)
