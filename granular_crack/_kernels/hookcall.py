"""Calling a component's compiled hook from inside a kernel, through the address of its code.

The kernels take a hook as an ``int64`` address (``granular_crack.hooks.hook_address``),
not as a numba dispatcher: a kernel typed on a dispatcher is a new
specialisation for every hook and is not reloaded from numba's on-disk cache
in a new process, while one typed on an integer compiles once, is cached,
and serves every hook. The call uses numba's own calling convention (the one
it uses between jitted functions, ``numba.core.callconv``), so arrays and
tuples pass as they do between any two jitted functions, and an exception
raised in the hook propagates out of the kernel. The caller must pass the
address of a function compiled for exactly these argument and return types,
which ``hook_address`` checks.
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba.core import cgutils, types
from numba.core.callconv import excinfo_t
from numba.extending import intrinsic


def _call(context: Any, builder: Any, restype: Any, argtys: Any, addr: Any, args: Any) -> Any:
    """Emit the call of the function at ``addr``; propagate its error status; return its value."""
    cc = context.call_conv
    fnty = cc.get_function_type(restype, argtys)
    fnptr = builder.inttoptr(addr, fnty.as_pointer())
    retty = cc.get_return_type(restype).pointee
    retval = cgutils.alloca_once(builder, retty)
    builder.store(cgutils.get_null_value(retty), retval)
    excinfo = cgutils.alloca_once(builder, ir.PointerType(excinfo_t), name="excinfo")
    real = [retval, excinfo, *cc._get_arg_packer(argtys).as_arguments(builder, args)]
    code = builder.call(fnptr, real)
    status = cc._get_return_status(builder, code, builder.load(excinfo))
    with cgutils.if_unlikely(builder, status.is_error):
        cc.return_status_propagate(builder, status)
    return context.get_returned_value(builder, restype, builder.load(retval))


@intrinsic
def call_crack_hook(typingctx, addr, grains, params, pile, log):  # type: ignore[no-untyped-def]
    """``hook(grains, params, pile, log)`` for the crack hook at ``addr``; returns nothing."""
    sig = types.none(addr, grains, params, pile, log)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        _call(context, builder, types.none, signature.args[1:], args[0], args[1:])
        return context.get_dummy_value()

    return sig, codegen


LOAD_RESULT = types.Tuple((types.float64, types.int64))


@intrinsic
def call_load_hook(typingctx, addr, scale, params, pile, log):  # type: ignore[no-untyped-def]
    """``hook(scale, params, pile, log) -> (scale, trigger)`` for the load hook at ``addr``."""
    sig = LOAD_RESULT(addr, scale, params, pile, log)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return _call(context, builder, LOAD_RESULT, signature.args[1:], args[0], args[1:])

    return sig, codegen


@intrinsic
def call_next_double(typingctx, fn, state):  # type: ignore[no-untyped-def]
    """``fn(state)`` for NumPy's C ``double next_double(void *state)`` at address ``fn``.

    ``fn`` and ``state`` are a bit generator's ``ctypes.next_double`` and
    ``ctypes.state_address`` (``granular_crack.hooks.uniform_source``): the
    draw is NumPy's own, on the generator's own state, so a hook and
    ``Generator.random()`` called from Python take one sequence between them.
    """
    sig = types.float64(fn, state)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        fnty = ir.FunctionType(ir.DoubleType(), [cgutils.voidptr_t])
        fnptr = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(fnptr, [builder.inttoptr(args[1], cgutils.voidptr_t)])

    return sig, codegen
