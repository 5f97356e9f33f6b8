"""Eight float64 lanes as one vector value in compiled kernels (numba intrinsics): the step kernel keeps
eight frames side by side in the last axis of its arrays and works on them with these, so that each
operation is one vector instruction (AVX-512: one register) whatever the auto-vectoriser would make of
the loop.

A vector is a ``UniTuple(float64, LANES)`` (``v[i]``: lane i). Every operation is lane by lane, IEEE
float64 as the scalar one (no fused multiply-add, no reordering, nothing across lanes but ``nonzero``'s
test), so each lane's result is the bits it would have computed alone.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.errors import TypingError
from numba.extending import intrinsic

LANES = 8
Lanes = types.UniTuple(types.float64, LANES)
_VEC = ir.VectorType(ir.DoubleType(), LANES)


def _vector(builder: ir.IRBuilder, value: ir.Value) -> ir.Value:
    """The LLVM vector of a lanes tuple."""
    vec = ir.Constant(_VEC, ir.Undefined)
    for i in range(LANES):
        vec = builder.insert_element(vec, builder.extract_value(value, i), ir.Constant(ir.IntType(32), i))
    return vec


def _tuple(context, builder: ir.IRBuilder, vec: ir.Value) -> ir.Value:
    """The lanes tuple of an LLVM vector."""
    out = ir.Constant(context.get_value_type(Lanes), ir.Undefined)
    for i in range(LANES):
        out = builder.insert_value(out, builder.extract_element(vec, ir.Constant(ir.IntType(32), i)), i)
    return out


def _check_array(ary, index) -> None:
    if not (isinstance(ary, types.Array) and ary.dtype == types.float64 and ary.layout == "C"):
        raise TypingError("lanes: a C-contiguous float64 array")
    count = len(index.types) if isinstance(index, types.BaseTuple) else 1
    if count != ary.ndim - 1:
        raise TypingError("lanes: the index of every axis but the last")


def _pointer(context, builder: ir.IRBuilder, aryty, ary, idxty, idx) -> ir.Value:
    """Pointer to the lanes ``ary[idx + (0,)]`` as an LLVM vector (indices taken as they are: no
    wraparound, no bounds check)."""
    arr = context.make_array(aryty)(context, builder, ary)
    if isinstance(idxty, types.BaseTuple):
        pairs = zip(cgutils.unpack_tuple(builder, idx, len(idxty.types)), idxty.types, strict=True)
    else:
        pairs = [(idx, idxty)]
    inds = [context.cast(builder, v, t, types.intp) for v, t in pairs] + [context.get_constant(types.intp, 0)]
    ptr = cgutils.get_item_pointer(context, builder, aryty, arr, inds)
    return builder.bitcast(ptr, _VEC.as_pointer())


@intrinsic
def load(typingctx, ary, index):
    """The lanes ``ary[index + (0,)]`` .. ``ary[index + (LANES - 1,)]`` (``index``: one int or a tuple)."""
    _check_array(ary, index)

    def codegen(context, builder, sig, args):
        ptr = _pointer(context, builder, sig.args[0], args[0], sig.args[1], args[1])
        return _tuple(context, builder, builder.load(ptr, align=8))
    return Lanes(ary, index), codegen


@intrinsic
def store(typingctx, ary, index, value):
    """``ary[index + (l,)] = value[l]`` for every lane l."""
    _check_array(ary, index)

    def codegen(context, builder, sig, args):
        ptr = _pointer(context, builder, sig.args[0], args[0], sig.args[1], args[1])
        builder.store(_vector(builder, args[2]), ptr, align=8)
        return context.get_dummy_value()
    return types.none(ary, index, Lanes), codegen


def _binary(name: str):
    @intrinsic
    def op(typingctx, a, b):
        def codegen(context, builder, sig, args):
            return _tuple(context, builder, getattr(builder, name)(_vector(builder, args[0]),
                                                                  _vector(builder, args[1])))
        return Lanes(Lanes, Lanes), codegen
    return op


add, sub, mul, div = (_binary(name) for name in ("fadd", "fsub", "fmul", "fdiv"))
add.__doc__, sub.__doc__, mul.__doc__, div.__doc__ = "a + b", "a - b", "a b", "a / b"


@intrinsic
def sqrt(typingctx, a):
    """The square root of every lane (correctly rounded, as ``math.sqrt``)."""
    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_VEC, [_VEC]),
                                            f"llvm.sqrt.v{LANES}f64")
        return _tuple(context, builder, builder.call(fn, [_vector(builder, args[0])]))
    return Lanes(Lanes), codegen


@intrinsic
def splat(typingctx, x):
    """x in every lane."""
    if not isinstance(x, types.Float):
        raise TypingError("lanes.splat: a float")

    def codegen(context, builder, sig, args):
        value = context.cast(builder, args[0], sig.args[0], types.float64)
        vec = ir.Constant(_VEC, ir.Undefined)
        for i in range(LANES):
            vec = builder.insert_element(vec, value, ir.Constant(ir.IntType(32), i))
        return _tuple(context, builder, vec)
    return Lanes(x), codegen


@intrinsic
def nonzero(typingctx, a):
    """Whether any lane is nonzero (NaN counts as nonzero)."""
    def codegen(context, builder, sig, args):
        mask = builder.fcmp_unordered("!=", _vector(builder, args[0]), ir.Constant(_VEC, [0.0] * LANES))
        bits = builder.bitcast(mask, ir.IntType(LANES))
        return builder.icmp_unsigned("!=", bits, ir.Constant(ir.IntType(LANES), 0))
    return types.boolean(Lanes), codegen


@intrinsic
def any_le(typingctx, a, b):
    """Whether a <= b in any lane."""
    def codegen(context, builder, sig, args):
        mask = builder.fcmp_ordered("<=", _vector(builder, args[0]), _vector(builder, args[1]))
        bits = builder.bitcast(mask, ir.IntType(LANES))
        return builder.icmp_unsigned("!=", bits, ir.Constant(ir.IntType(LANES), 0))
    return types.boolean(Lanes, Lanes), codegen


@intrinsic
def neg(typingctx, a):
    """-a (the sign flipped, zeros too)."""
    def codegen(context, builder, sig, args):
        return _tuple(context, builder, builder.fneg(_vector(builder, args[0])))
    return Lanes(Lanes), codegen


def _pick(op: str, doc: str):
    @intrinsic
    def pick(typingctx, a, b):
        def codegen(context, builder, sig, args):
            va, vb = _vector(builder, args[0]), _vector(builder, args[1])
            return _tuple(context, builder, builder.select(builder.fcmp_ordered(op, vb, va), vb, va))
        return Lanes(Lanes, Lanes), codegen
    pick.__doc__ = doc
    return pick


maximum = _pick(">", "max(a, b) in every lane as numba's: b where b > a, else a.")
minimum = _pick("<", "min(a, b) in every lane as numba's: b where b < a, else a.")


@intrinsic
def where_less(typingctx, a, b, x, y):
    """x where a < b, else y, in every lane."""
    def codegen(context, builder, sig, args):
        mask = builder.fcmp_ordered("<", _vector(builder, args[0]), _vector(builder, args[1]))
        picked = builder.select(mask, _vector(builder, args[2]), _vector(builder, args[3]))
        return _tuple(context, builder, picked)
    return Lanes(Lanes, Lanes, Lanes, Lanes), codegen
