"""Helpers of the package's compiled kernels (numba), below every subpackage."""

from __future__ import annotations

import math

from numba import config, njit
from numba.extending import intrinsic

# numba leaves LLVM's SLP vectoriser off by default; it packs the straight-line float work of the
# package's kernels (read at each compilation; it does not reorder float operations). Set here, where
# every kernel module takes its options from, so that no kernel's code depends on import order.
config.SLP_VECTORIZE = 1
# The options of every kernel: cached on disk, the GIL released, numpy's float error rules.
JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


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
