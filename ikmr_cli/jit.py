"""Helpers of the package's compiled kernels (numba), below every subpackage."""

from __future__ import annotations

from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c rounded once (LLVM's fused multiply-add), in the arguments' float type: how torch's
    vector norms sum their squares, for kernels that must give torch's bits."""
    def codegen(context, builder, signature, args):
        return builder.fma(*args)
    return a(a, b, c), codegen
