"""The fused multiply-add of the zero-set kernels (a numba intrinsic: LLVM's ``fma``)."""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` with a single rounding (LLVM's ``fma``).

    The Bernstein nets and power forms are accumulated as chains of fused
    multiply-adds in a fixed order, the order of the BLAS kernels behind
    numpy's ``einsum`` / ``@`` on FMA hardware, so they are reproducible bit for
    bit.
    """
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        dbl = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [dbl], ir.FunctionType(dbl, [dbl] * 3))
        return builder.call(fn, args)

    return sig, codegen
