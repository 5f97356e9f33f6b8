"""Helpers of the package's compiled kernels (numba), below every subpackage."""

from __future__ import annotations

import math

from numba import njit
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c rounded once (LLVM's fused multiply-add), in the arguments' float type: how torch's
    vector norms sum their squares, for kernels that must give torch's bits."""
    def codegen(context, builder, signature, args):
        return builder.fma(*args)
    return a(a, b, c), codegen


@njit(inline="always")
def fma_norm(x: float, y: float, z: float) -> float:
    """The length of (x, y, z) as torch's vector norm sums it: sqrt(fma(z, z, fma(y, y, x x)))."""
    return math.sqrt(fma(z, z, fma(y, y, x * x)))
