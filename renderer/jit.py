"""The Numba presets every kernel uses: one fastmath set, on-disk caching."""
import contextlib
import hashlib
import os
import pickle
import sys
import uuid

import llvmlite
import numba
from llvmlite import binding as llvm
from llvmlite import ir
from numba.core import cgutils, environment, types
from numba.core.caching import FunctionCache
from numba.core.compiler_lock import global_compiler_lock
from numba.core.registry import CPUDispatcher
from numba.core.runtime import nrtdynmod
from numba.core.runtime.nrt import _nrt, rtsys
from numba.extending import intrinsic

# Numba's OpenMP threads wait actively (spin) by libgomp's default. The `gouraud` command asks
# for passive waiting (cli/main.py: OMP_WAIT_POLICY); the library sets no process-wide setting.

# Deliberate fastmath set: no 'nnan'/'ninf', so +inf in the z-buffer and NaN guards still behave,
# and no 'reassoc', so a kernel gives the same bits for the same inputs on every call (the
# adaptive split relies on that to place a shared edge's vertex identically from both sides).
FASTMATH = {"nsz", "arcp", "contract", "afn"}
# Numba's default error model ("python") puts a zero check on every float division, raising
# ZeroDivisionError, and that branch keeps LLVM's loop vectoriser out of every loop with a
# division (a span Blinn-Phong loop: 5.4 ns per pixel so, 0.99 with "numpy"; notes/numba-simd).
# With "numpy" a division by zero gives inf/NaN (an integer one 0), so every division carries
# its own guard, as the project's standards ask anyway, and kernels never raise.
ERROR_MODEL = "numpy"
PRESET = dict(cache=True, fastmath=FASTMATH, nogil=True, error_model=ERROR_MODEL)



class _LoadingCache(FunctionCache):
    """Numba's on-disk cache, loading a cached kernel without first refreshing the compiler's
    registries. Numba's own load_overload refreshes them before every load, and the first
    refresh imports and registers all of Numba's typing and lowering libraries (random,
    polynomial, typed containers, ...): about 170-300 ms, two fifths of a warm `gouraud render`,
    for nothing a cached kernel uses. Loading needs only the runtime's symbols (NRT); a cache
    miss compiles as before, and compiling refreshes the registries itself."""

    def load_overload(self, sig, target_context):
        start_runtime(target_context, self._cache_path)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)


# Only where Numba's cache has the private methods the override calls (0.60 to 0.68 do).
_FAST_LOAD = all(hasattr(FunctionCache, name)
                 for name in ("_load_overload", "_guard_against_spurious_io_errors"))
# And where its runtime is built as start_runtime rebuilds it (0.60 to 0.68).
_RUNTIME_CACHE = (hasattr(nrtdynmod, "create_nrt_module") and hasattr(_nrt, "c_helpers")
                  and hasattr(rtsys, "_init") and hasattr(type(rtsys), "library"))


def _runtime_key(target_context):
    """What the runtime's machine code depends on: Numba, llvmlite, the target and its CPU
    features, the optimisation level."""
    codegen = target_context.codegen()
    return repr((numba.__version__, llvmlite.__version__, llvm.get_process_triple(),
                 llvm.get_host_cpu_name(), getattr(codegen, "_tm_features", None),
                 numba.config.OPT)).encode()


def runtime_cache_file(target_context, folder):
    """The file start_runtime keeps the runtime's machine code in, in folder."""
    digest = hashlib.sha256(_runtime_key(target_context)).hexdigest()[:16]
    return os.path.join(folder, f"gouraud-runtime-{digest}.nbr")


def start_runtime(target_context, folder):
    """rtsys.initialize(target_context), with the runtime's own compiled functions (NRT_incref,
    NRT_decref and the few others Numba writes in LLVM IR) loaded from a cache file in folder,
    written on first use, instead of compiled from IR: compiling them took 20-25 ms of every
    warm `gouraud render`, loading them takes 3-4 ms. A file that does not match this Numba,
    llvmlite and CPU, or does not read back whole, is ignored and rewritten."""
    if rtsys._init:
        return
    if not _RUNTIME_CACHE or numba.config.NRT_STATS:
        rtsys.initialize(target_context)
        return
    with global_compiler_lock:
        if rtsys._init:
            return
        # As rtsys.initialize does: the C helpers' addresses, for the compiled code to call.
        for py_name, address in _nrt.c_helpers.items():
            llvm.add_symbol(py_name if py_name.startswith("_") else "NRT_" + py_name, address)
        path = runtime_cache_file(target_context, folder)
        key = _runtime_key(target_context)
        library = _cached_runtime(target_context, path, key)
        if library is None:
            module, library = nrtdynmod.create_nrt_module(target_context)
            library.enable_object_caching()
            library.add_ir_module(module)
            library.finalize()
            _save_runtime(path, key, library.serialize_using_object_code())
        rtsys._library = library
        rtsys._init = True


def _cached_runtime(target_context, path, key):
    """The runtime library stored at path for key, or None."""
    try:
        with open(path, "rb") as f:
            stored_key, digest, payload = pickle.load(f)
        if stored_key != key or hashlib.sha256(payload).digest() != digest:
            return None
        return target_context.codegen().unserialize_library(pickle.loads(payload))
    except Exception:  # missing, unreadable, truncated, from another version: compile instead
        return None


def _save_runtime(path, key, state):
    """Write (key, digest, payload) to path whole or not at all (a temporary file renamed into
    place, so a concurrent reader never sees half of it)."""
    payload = pickle.dumps(state)
    temporary = f"{path}.{os.getpid()}.tmp"
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(temporary, "wb") as f:
            pickle.dump((key, hashlib.sha256(payload).digest(), payload), f)
        os.replace(temporary, path)
    except OSError:  # a read-only cache: compile the runtime in every process, as Numba does
        with contextlib.suppress(OSError):
            os.remove(temporary)


def _rebuild_env(modname, consts, env_name):
    """numba.core.environment._rebuild_env (which unpickles a cached function's Environment),
    without importing a module of Numba's own that no one has imported yet for a function that
    holds no constants: numpy.empty's implementation, in every kernel that allocates, names
    numba.np.arrayobj, whose import (with the string and hashing modules it imports) took 25 ms
    of every warm `gouraud render`. An Environment's globals are read only by object-mode code
    and by closures made at run time, neither of which our nopython kernels or Numba's own
    implementations in them have; the module's name is kept, so the environment pickles as
    before."""
    if (not consts and modname not in sys.modules and modname.startswith("numba.")
            and environment.lookup_environment(env_name) is None):
        env = environment.Environment({"__name__": modname})
        env.env_name = env_name
        environment.Environment._memo[env_name] = env
        return env
    return _numba_rebuild_env(modname, consts, env_name)


# Only where the cache's pickles name the function replaced (Numba 0.60 to 0.68 do).
_numba_rebuild_env = getattr(environment, "_rebuild_env", None)
if (_numba_rebuild_env is not None and hasattr(environment, "lookup_environment")
        and hasattr(environment.Environment, "_memo")):
    environment._rebuild_env = _rebuild_env


def package_source_stamp(root=os.path.dirname(os.path.abspath(__file__))):
    """(path, mtime, size) of every .py file under root (the package), sorted.

    Numba keys a cached kernel to its own source file alone, but a kernel's machine code holds
    every kernel it calls: after an edit of pixels.py, the tile kernel of tiles.py loaded from
    the cache still ran the old pixel passes. Each kernel's cache entry is therefore keyed to
    the whole package's sources (set on its cache file in _preset): any edit recompiles,
    never loads stale code. An installed package's files do not change, so users lose
    nothing."""
    stamp = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                st = os.stat(path)
                stamp.append((os.path.relpath(path, root), st.st_mtime, st.st_size))
    return tuple(stamp)


SOURCE_STAMP = package_source_stamp()


# A compiled function passed to a kernel as an argument is part of the kernel's signature (each
# dispatcher is a type of its own), and so of the key its machine code is cached under. Numba
# pickles a dispatcher in that key by a random per-process id, so a new process never found the
# entry; an id fixed by the function's module and name is the same in every process, and
# unpickling it gives back the module's own dispatcher (Dispatcher._rebuild looks the id up
# first). Dispatcher._set_uuid is private (numba 0.68 has it); without it such kernels still
# work, compiled in each process.
_STABLE_ID = hasattr(numba.core.dispatcher.Dispatcher, "_set_uuid")


class _Kernel(CPUDispatcher):
    """A dispatcher compiling one specialisation per argument type, never one per constant.
    Numba types a call from a kernel with its arguments as the caller typed them, and a counter
    just set to 0 is Literal[int](0) there (SSA gives each assignment its own type), so a callee
    was compiled again for each such constant: in a cold adaptive render 19 extra
    specialisations. Kernels here never dispatch on a value (no numba.literally)."""

    def get_call_template(self, args, kws):
        return super().get_call_template(tuple(types.unliteral(a) for a in args),
                                         {k: types.unliteral(v) for k, v in kws.items()})


def _preset(argument=False, **options):
    """A decorator: numba.njit with PRESET and options (which override PRESET's), a _Kernel
    loading from the cache as above; argument: the function is passed to kernels as an argument
    (module-level functions only)."""
    decorate = numba.njit(**{**PRESET, **options})

    def jit(func):
        dispatcher = decorate(func)
        if type(dispatcher) is CPUDispatcher:
            dispatcher.__class__ = _Kernel
        if _FAST_LOAD and type(getattr(dispatcher, "_cache", None)) is FunctionCache:
            dispatcher._cache.__class__ = _LoadingCache
        cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
        if hasattr(cache_file, "_source_stamp"):
            cache_file._source_stamp = SOURCE_STAMP
        # (NUMBA_DISABLE_JIT gives back the plain function: nothing to name.)
        if argument and _STABLE_ID and hasattr(dispatcher, "_set_uuid"):
            name = f"{func.__module__}.{func.__qualname__}"
            if "<locals>" in name:
                raise TypeError(f"{name}: only a module-level function can be passed to kernels")
            dispatcher._set_uuid(str(uuid.uuid5(uuid.NAMESPACE_URL, "gouraud-kernel:" + name)))
        return dispatcher

    return jit


njit = _preset()
njit_parallel = _preset(parallel=True)
# Without Numba's runtime (no reference counting, no allocation): for per-face work taking many
# arrays, called from a loop. Numba counts each array argument (and each alias an IR-inlined
# helper binds) on entry and exit with atomic adds, and where a call or an allocation lies in
# between LLVM cannot drop the pairs; in the adaptive split's decisions that was a fifth of the
# time. Such a function gets its scratch arrays from its caller.
njit_no_nrt = _preset(_nrt=False)
# For small helpers taking arrays, called per face or per pixel: inlined at Numba's IR level, so
# no call passes the arrays (a call increments and decrements each array's reference count, and
# on several threads those shared counters cost more than the work). The inlined body still
# counts the aliases it binds where LLVM cannot prove the pairs away (see njit_no_nrt). Reading
# an array field of a tuple in a hot loop is counted the same way, so callers bind such fields
# once, outside.
njit_inline = _preset(inline="always")
# For a variant's function passed to a kernel (tiles.SHADE: one compiled kernel per variant,
# kept in the disk cache across processes).
njit_argument = _preset(argument=True)


def intrinsic_or_python(fallback):
    """Decorator: an intrinsic, or under NUMBA_DISABLE_JIT (where the kernels run as Python,
    which cannot call an intrinsic) its Python equivalent, `fallback`."""
    def decorate(definition):
        return fallback if numba.config.DISABLE_JIT else intrinsic(definition)
    return decorate


def _fetch_add_in_python(counters, index, value):
    before = int(counters[index])  # (without the JIT no other thread runs: on_threads)
    counters[index] += value
    return before


# (No Python equivalent: under NUMBA_DISABLE_JIT the adaptive split does not match its
# compiled self, so calling it fails loudly there rather than giving another image.)
@intrinsic
def cycles(typingctx):
    """The CPU's cycle counter (LLVM's readcyclecounter: the time-stamp counter on x86-64; 0
    where the target has none), for a kernel's own per-phase profile: reading it costs some
    tens of cycles, where a call back to Python's clock from a kernel is not possible."""
    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        return builder.call(builder.module.declare_intrinsic("llvm.readcyclecounter",
                                                             fnty=fnty), [])
    return types.int64(), codegen


@intrinsic_or_python(_fetch_add_in_python)
def fetch_add(typingctx, counters, index, value):
    """counters[index] += value, atomically; returns the value before (LLVM atomicrmw add,
    sequentially consistent). counters: a 1-D int64 array; index and value: integers. For
    handing out work items to a kernel's threads without Numba's dynamic scheduling, whose
    hand-out takes a lock that, with OMP_WAIT_POLICY=PASSIVE (the command's), sleeps and wakes
    the threads (a 4K Phong tile pass on 2 threads: 39 ms so, 30 with spinning threads)."""
    if not (isinstance(counters, types.Array) and counters.dtype == types.int64
            and counters.ndim == 1 and isinstance(index, types.Integer)
            and isinstance(value, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        array_type, index_type, value_type = signature.args
        array = context.make_array(array_type)(context, builder, args[0])
        at = context.cast(builder, args[1], index_type, types.intp)
        amount = context.cast(builder, args[2], value_type, types.int64)
        pointer = cgutils.get_item_pointer(context, builder, array_type, array, [at],
                                           wraparound=False)
        return builder.atomic_rmw("add", pointer, amount, "seq_cst")
    return types.int64(counters, index, value), codegen


@contextlib.contextmanager
def one_thread_if(small):
    """Within the block, parallel kernels run on the calling thread alone if `small` (a chunk
    of work or less: waking the worker threads costs more than such work). Kernels give the
    same results on any number of threads, so this changes only the time."""
    if not small:
        yield
        return
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


# (process id, threads, ThreadPoolExecutor): on_threads' pool, made on first use.
_pool = None


def on_threads(kernel, workers, *args):
    """kernel(thread, *args) for thread = 0 .. workers - 1 at once, thread 0 on this thread and
    the others on a pool of Python threads (the kernels release the GIL: PRESET's nogil), for
    kernels that hand out their work themselves (fetch_add). A Numba parallel loop (prange)
    running the same work compiles seconds longer (its gufunc library links and optimises the
    loop body's code again); a pool thread starts later than Numba's own, so this suits one
    long call per frame (the tile pass), not the many short per-frame kernels."""
    if workers <= 1 or numba.config.DISABLE_JIT:
        # (Without the JIT the kernels are Python, holding the GIL, and fetch_add's Python
        # equivalent is atomic only on one thread: the workers run one after the other.)
        for thread in range(max(workers, 1)):
            kernel(thread, *args)
        return
    global _pool
    if _pool is None or _pool[0] != os.getpid() or _pool[1] < workers - 1:
        # (A forked child has the parent's pool object but not its threads: a new one.)
        from concurrent.futures import ThreadPoolExecutor

        size = max(workers - 1, numba.config.NUMBA_NUM_THREADS - 1)
        _pool = (os.getpid(), size, ThreadPoolExecutor(size, thread_name_prefix="gouraud"))
    from concurrent.futures import wait

    others = [_pool[2].submit(kernel, thread, *args) for thread in range(1, workers)]
    try:
        kernel(0, *args)
    finally:
        wait(others)  # all of them, even if one failed: none may still write when we return
    for future in others:
        future.result()  # (raises what a worker raised)


@contextlib.contextmanager
def on_first_compile(callback):
    """Within the block, call callback() once, when the first kernel starts compiling (a cache
    miss: loading a cached kernel does not count), so a caller can say why it waits."""
    from numba.core import event

    class Once(event.Listener):
        def __init__(self):
            self.called = False

        def on_start(self, e):
            if not self.called:
                self.called = True
                callback()

        def on_end(self, e):
            pass

    with event.install_listener("numba:compile", Once()):
        yield
