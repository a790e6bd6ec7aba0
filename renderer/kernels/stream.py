"""Streaming (non-temporal) stores for writing frame-sized float32 spans.

A plain store to memory not in cache first reads the line (read for ownership), so filling a
frame much larger than the last-level cache moves its bytes twice. A non-temporal store writes
whole lines through the write-combining buffers without reading them; LLVM emits one for a
store carrying !nontemporal metadata (vmovntps for an aligned 8-float vector). The loop
vectoriser will not make these from a scalar loop (it needs the alignment proven), hence the
explicit vector store here. The stores are weakly ordered: a writer ends with store_fence()
before other threads may read what it wrote.
"""
import platform

import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from ..jit import njit_inline

X86 = platform.machine().lower() in ("x86_64", "amd64", "i386", "i686")
VECTOR = 8            # float32 per streaming store
VECTOR_BYTES = 4 * VECTOR


@intrinsic
def _stream_vector(typingctx, dst, dst_index, src, src_index):
    """dst[dst_index:dst_index + 8] = src[src_index:src_index + 8] (1-D float32 arrays) as one
    non-temporal store. Caller guarantees both ranges in bounds and dst's address at dst_index
    a multiple of 32 bytes."""
    ok = (isinstance(dst, types.Array) and isinstance(src, types.Array)
          and dst.dtype == types.float32 and src.dtype == types.float32
          and dst.ndim == 1 and src.ndim == 1 and isinstance(dst_index, types.Integer)
          and isinstance(src_index, types.Integer))
    if not ok:
        return None

    def codegen(context, builder, signature, args):
        d = context.make_array(signature.args[0])(context, builder, args[0])
        s = context.make_array(signature.args[2])(context, builder, args[2])
        vec = ir.VectorType(ir.FloatType(), VECTOR)
        value = builder.load(builder.bitcast(builder.gep(s.data, [args[3]]), vec.as_pointer()),
                             align=4)
        store = builder.store(value, builder.bitcast(builder.gep(d.data, [args[1]]),
                                                     vec.as_pointer()), align=VECTOR_BYTES)
        store.set_metadata("nontemporal",
                           builder.module.add_metadata([ir.Constant(ir.IntType(32), 1)]))
        return context.get_dummy_value()

    return types.void(dst, dst_index, src, src_index), codegen


@intrinsic
def _fence(typingctx):
    def codegen(context, builder, signature, args):
        if X86:
            # sfence: LLVM lowers even a seq_cst fence to a locked no-op on x86, which is not
            # documented to order non-temporal stores on every x86 vendor.
            fn = cgutils.get_or_insert_function(builder.module,
                                                ir.FunctionType(ir.VoidType(), []),
                                                "llvm.x86.sse.sfence")
            builder.call(fn, [])
        else:
            builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.void(), codegen


@njit_inline
def store_fence():
    """Make this thread's streaming stores visible before anything it does next."""
    _fence()


@njit_inline
def stream_copy(dst, start, src, count):
    """dst[start:start + count] = src[:count] (1-D float32, count <= len(src)), the aligned
    middle with streaming stores, the ends with plain ones (all plain in an array whose address
    is not a multiple of 4, which numpy allows). start, count: uint64."""
    address = np.uint64(dst.ctypes.data) + np.uint64(4) * start
    head = ((np.uint64(VECTOR_BYTES) - address % np.uint64(VECTOR_BYTES))
            % np.uint64(VECTOR_BYTES)) // np.uint64(4)
    if address % np.uint64(4) != 0:
        head = count
    head = min(head, count)
    for i in range(head):
        dst[start + i] = src[i]
    i = head
    while i + np.uint64(VECTOR) <= count:
        _stream_vector(dst, start + i, src, i)
        i += np.uint64(VECTOR)
    for k in range(i, count):
        dst[start + k] = src[k]
