"""Borrowed views of the scene's arrays: the same data, no reference counting in the path loop.

Numba counts references to every array it holds (an atomic increment and decrement through a
call to NRT_incref / NRT_decref). Each helper inlined into the path loop that takes the scene's
geometry or materials tuple copies the tuple, and the copy increments and later decrements every
array in it: ~46 atomic operations a time. LLVM's reference-count pruning removes the pairs
where nothing lies between them, but not where a real call does (Embree's ray query, the
sampler): on a 1k-triangle mesh scene these counts were 43% of the kernel's time (perf).

``borrowed`` returns the tuple with every array's reference-count handle (its meminfo) cleared:
the counting calls still happen but find nothing to count, and return at once. The views own
nothing, so whoever calls ``borrowed`` keeps the owning tuple alive for as long as the views are
used (``keep_alive`` after the last use: Numba releases a variable right after its last use).
The arithmetic is untouched, so images keep their bits.
"""
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def borrowed(typingctx, tup):
    """tup (a tuple of arrays and scalars) with each array's meminfo set to NULL."""
    if not isinstance(tup, types.BaseTuple):
        return None

    def codegen(context, builder, signature, args):
        (ty,), (value,) = signature.args, args
        out = value
        for i, member in enumerate(ty):
            if isinstance(member, types.Array):
                arr = context.make_array(member)(context, builder, builder.extract_value(value, i))
                arr.meminfo = cgutils.get_null_value(arr.meminfo.type)
                out = builder.insert_value(out, arr._getvalue(), i)
        return out

    return tup(tup), codegen


@intrinsic
def keep_alive(typingctx, value):
    """Uses value, so that Numba keeps it alive up to here (it generates nothing)."""
    def codegen(context, builder, signature, args):
        return context.get_dummy_value()

    return types.none(value), codegen
