"""One formula, two evaluations: CasADi symbols and numpy arrays.

Every formula of the paper is written once, over CasADi operations. The `dual` decorator makes
such a function callable with numbers too: the first numeric call with a given argument shape
builds a `casadi.Function` from the same code over fresh ``SX`` symbols (cached per shape), and
later calls evaluate it. Arguments that are not numbers (frozen dataclasses such as
`Intrinsics`, ints, strings) are treated as build-time constants and become part of the cache
key. Outputs come back as Python floats (1x1), 1-D arrays (column vectors) or 2-D arrays.

`native` compiles a Function that runs in a hot loop to machine code (CasADi's C code
generation and the system's C compiler, cached on disk) instead of evaluating it in CasADi's
virtual machine.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import inspect
import logging
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, cast, overload

import casadi as ca
import numpy as np

from cinema_env.native_cache import (
    library_location,
    make_private,
    native_code_enabled,
    warn_unavailable,
)

_LOG = logging.getLogger(__name__)

SHARED_LIBRARY_FLAGS = ("-shared", "-fPIC", "-ffp-contract=off")
"""A position-independent shared library without fused multiply-adds: the compiled code rounds
like CasADi's virtual machine and like the Python it restates (every native library here)."""

Symbolic = ca.SX | ca.MX
_SYMBOLIC_TYPES = (ca.SX, ca.MX)
_NUMERIC_TYPES = (np.ndarray, float, int, np.floating, np.integer, list, tuple, ca.DM)


def is_symbolic(*values: Any) -> bool:
    """True when any value is a CasADi SX or MX expression."""
    return any(isinstance(value, _SYMBOLIC_TYPES) for value in values)


def _is_numeric(value: Any) -> bool:
    if isinstance(value, (np.ndarray, float)):
        return True
    if isinstance(value, bool):
        return False
    if isinstance(value, (list, tuple)):
        return len(value) > 0 and all(isinstance(v, (int, float, np.number)) for v in value)
    return isinstance(value, _NUMERIC_TYPES)


def _shape_of(value: Any) -> tuple[int, int]:
    if isinstance(value, np.ndarray) and value.ndim <= 2:
        return (value.shape + (1, 1))[:2] if value.ndim else (1, 1)
    if isinstance(value, (float, int)):
        return (1, 1)
    if isinstance(value, ca.DM):
        return value.shape
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        return (1, 1)
    if array.ndim == 1:
        return (array.shape[0], 1)
    if array.ndim == 2:
        return array.shape
    raise ValueError(f"expected a scalar, vector or matrix, got an array of shape {array.shape}")


def _cache_key(args: Sequence[Any]) -> tuple[Any, ...]:
    """What a formula's numeric Function depends on: each numeric argument's shape and each
    constant argument itself."""
    return tuple(_shape_of(a) if _is_numeric(a) else ("const", a) for a in args)


class DualFunction(Protocol):
    """What `dual` makes of a formula: called with symbols it runs as written (symbolic
    results); called with numbers it evaluates the formula's compiled Function (floats and
    arrays). `evaluator` gives that Function bound to buffers for a hot loop."""

    symbolic_cache: dict[tuple[Any, ...], _NumericEvaluator]
    evaluator: Callable[..., _NumericEvaluator]

    def __call__(self, *args: Any) -> Any: ...


@overload
def dual(fn: Callable[..., Any], *, outputs: Sequence[str] = ()) -> DualFunction: ...


@overload
def dual(
    fn: None = None, *, outputs: Sequence[str] = ()
) -> Callable[[Callable[..., Any]], DualFunction]: ...


def dual(
    fn: Callable[..., Any] | None = None, *, outputs: Sequence[str] = ()
) -> DualFunction | Callable[[Callable[..., Any]], DualFunction]:
    """Make a CasADi-written formula callable with numpy arrays as well as with symbols.

    Used bare (``@dual``) or with the names of the formula's outputs
    (``@dual(outputs=("terms", ...))``): the built `casadi.Function`'s inputs carry the
    formula's parameter names and its outputs these names (default ``o0``, ``o1``, ...), so an
    evaluator binds arrays by name (`_NumericEvaluator.bind`, `output`)."""
    if fn is None:
        return functools.partial(dual, outputs=tuple(outputs))
    output_names = tuple(outputs)
    cache: dict[tuple[Any, ...], _NumericEvaluator] = {}
    # Constants are looked up by identity first (hashing a dataclass per call is slow); the
    # evaluator keeps them alive so that an id is never reused while it is a key.
    by_identity: dict[tuple[Any, ...], _NumericEvaluator] = {}

    @functools.wraps(fn)
    def wrapper(*args: Any) -> Any:
        if is_symbolic(*args):
            return fn(*args)
        fast_key = tuple(_shape_of(a) if _is_numeric(a) else id(a) for a in args)
        evaluator = by_identity.get(fast_key)
        if evaluator is None:
            key = _cache_key(args)
            evaluator = cache.get(key)
            if evaluator is None:
                evaluator = _NumericEvaluator(fn, args, output_names=output_names)
                cache[key] = evaluator
            evaluator.keep_alive.extend(a for a in args if not _is_numeric(a))
            by_identity[fast_key] = evaluator
        return evaluator(args)

    templates: dict[tuple[Any, ...], _NumericEvaluator] = {}

    def evaluator(*args: Any, compiled: bool = True) -> _NumericEvaluator:
        """The formula for arguments shaped like `args` (constants fixed) as `native` machine
        code (with `compiled`; else CasADi's virtual machine), for hot loops that fill its
        `inputs` and read its `outputs` in place around `evaluate()`, skipping the per-call
        look-up and conversions of the plain call. Each call gets its own buffers; the
        Function is built once per argument shapes and constants (and reused)."""
        key = (compiled, *_cache_key(args))
        try:
            template = templates.get(key)
        except TypeError:  # an unhashable constant: no reuse
            return _NumericEvaluator(fn, args, compile_native=compiled, output_names=output_names)
        if template is None:
            template = _NumericEvaluator(fn, args, compile_native=compiled,
                                         output_names=output_names)
            templates[key] = template
        return template.fresh()

    typed = cast(DualFunction, wrapper)
    typed.symbolic_cache = cache
    typed.evaluator = evaluator
    return typed


def native(function: ca.Function, optimization: str = "-O2") -> ca.Function:
    """`function` as compiled machine code with the same inputs and outputs, or `function`
    itself when no C compiler is found or compilation fails.

    `optimization` is gcc's level: "-O1" builds large generated functions (the MPCC's
    preparation: 1.6 MB of C) in two thirds of -O2's time and runs them as fast. The library
    is built once (by any process) by `compiled_library` and loaded from its cache.
    """
    generator = ca.CodeGenerator(f"{function.name()}.c")
    generator.add(function)
    library = compiled_library(
        function.name(), {"f.c": generator.dump()}, "f.c", (optimization, *SHARED_LIBRARY_FLAGS)
    )
    if library is None:
        return function
    try:
        return ca.external(function.name(), str(library))
    except RuntimeError as error:
        _LOG.debug("keeping CasADi's virtual machine for %s: %s", function.name(), error)
        return function


def bound_array(array: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    """`array`, which C code will read or write in place: ValueError unless it is a contiguous
    float64 array of `shape`."""
    if array.dtype != np.float64 or not array.flags.c_contiguous or array.shape != shape:
        raise ValueError(f"{name} must be a contiguous float64 array of shape {shape}, got "
                         f"{array.dtype} {array.shape}")
    return array


def open_library(
    path: Path | None, signatures: Mapping[str, tuple[Any, Sequence[Any] | None]]
) -> ctypes.CDLL | None:
    """The library `compiled_library` built at `path`, opened for ctypes, with each named
    function's (result type, argument types) set (None argument types: left unset); None where
    `path` is None or the library does not load or lacks one of the functions."""
    if path is None:
        return None
    try:
        library = ctypes.CDLL(str(path))
        for name, (result, arguments) in signatures.items():
            function = getattr(library, name)
            function.restype = result
            if arguments is not None:
                function.argtypes = list(arguments)
    except (OSError, AttributeError) as error:
        _LOG.debug("could not open %s: %s", path, error)
        return None
    return library


def preconverted_call(
    library: ctypes.CDLL, name: str, arguments: Sequence[Any]
) -> tuple[Callable[..., Any], tuple[Any, ...]]:
    """Library function `name` (opened by `open_library`, with its argument types set) as a
    function without argument types, and `arguments`, its leading arguments, converted to
    those types once. Calling the function with the converted arguments (and any further ones
    as ctypes objects) skips the conversion ctypes makes per argument and call (about 0.3
    microseconds each), which counts on hot paths."""
    typed = getattr(library, name)
    converted = tuple(
        kind(value) for kind, value in zip(typed.argtypes, arguments, strict=False)
    )
    bare = library._FuncPtr((name, library))
    bare.restype = typed.restype
    return bare, converted


def compiled_library(
    name: str, files: dict[str, str], main: str, arguments: Sequence[str],
    libraries: Sequence[str] = (), compiler_variable: str = "CC", default_compiler: str = "cc",
) -> Path | None:
    """A shared library built from source texts `files` (name -> text), compiling `main`
    with `arguments` and linking `libraries` (after it), by the compiler `$compiler_variable`
    (default `default_compiler`); None when `native_cache.NATIVE_CACHE_ENV` is "off", there is
    no compiler (a warning, once per process: `native_cache.warn_unavailable`) or the build
    fails.

    The sources, arguments and compiler are hashed; the library is built once (by any process)
    into the per-user cache folder (`cinema_env.native_cache`: only files this user owns are
    loaded), under a temporary name renamed into place, and reused from there.
    """
    if not native_code_enabled():
        return None
    wanted = os.environ.get(compiler_variable, default_compiler)
    compiler = shutil.which(wanted)
    if compiler is None:
        warn_unavailable(f"no compiler {wanted!r} found (${compiler_variable})")
        return None
    key = "\n".join(
        [compiler, *arguments, *libraries, *(f"{k}\n{v}" for k, v in sorted(files.items()))]
    )
    digest = hashlib.sha256(key.encode()).hexdigest()[:24]
    library, built = library_location(f"{name}_{digest}.so")
    if built:
        return library
    _LOG.info("compiling %s to C once (cached in %s)", name, library.parent)
    try:
        with tempfile.TemporaryDirectory(dir=library.parent) as work:
            for file_name, text in files.items():
                (Path(work) / file_name).write_text(text)
            output = Path(work) / "built.so"
            subprocess.run(
                [compiler, *arguments, "-o", str(output), str(Path(work) / main), *libraries],
                check=True, capture_output=True,
            )
            make_private(output)
            os.replace(output, library)
    except (OSError, subprocess.CalledProcessError) as error:
        # (Callers may try another variant; a missing compiler is what warn_unavailable flags.)
        _LOG.info("could not build %s: %s", name, error)
        return None
    return library


def array_buffer(
    function: ca.Function,
) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...], Any, Callable[[], None]]:
    """`function`'s buffer API bound to one zeroed flat float64 array per input and per output
    (its nonzeros, column-major): (inputs, outputs, buffer, trigger). Calling `trigger`
    evaluates the inputs' current numbers into the outputs without SWIG's per-call
    conversions; `buffer.stats()` reports the evaluation."""
    inputs = tuple(np.zeros(function.nnz_in(i)) for i in range(function.n_in()))
    outputs = tuple(np.zeros(function.nnz_out(i)) for i in range(function.n_out()))
    buffer, trigger = function.buffer()
    # (casadi's stub lists set_arg's and set_res's C++ size argument, which SWIG takes from the
    # memoryview itself.)
    for k, array in enumerate(inputs):
        buffer.set_arg(k, array.data)  # type: ignore[call-arg]
    for k, array in enumerate(outputs):
        buffer.set_res(k, array.data)  # type: ignore[call-arg]
    return inputs, outputs, buffer, trigger


class _NumericEvaluator:
    """A compiled `casadi.Function` of one formula, evaluated through CasADi's buffer API.

    The buffer API skips SWIG's per-call conversions: inputs are copied into preallocated
    column-major arrays and the generated virtual machine runs in about a microsecond (or
    `native` code with `compile_native`).
    """

    def __init__(
        self, fn: Callable[..., Any], args: tuple[Any, ...], compile_native: bool = False,
        output_names: Sequence[str] = (),
    ) -> None:
        self.keep_alive: list[Any] = []
        self._numeric = [i for i, a in enumerate(args) if _is_numeric(a)]
        names = _parameter_names(fn, len(args))
        symbols = {i: ca.SX.sym(names[i], *_shape_of(args[i])) for i in self._numeric}
        result = fn(*[symbols.get(i, a) for i, a in enumerate(args)])
        self._is_tuple = isinstance(result, tuple)
        outputs = [ca.densify(ca.SX(o)) for o in (result if self._is_tuple else (result,))]
        if output_names and len(output_names) != len(outputs):
            raise ValueError(f"{fn.__name__} has {len(outputs)} outputs, named {output_names}")
        self.function = ca.Function(
            fn.__name__, [symbols[i] for i in self._numeric], outputs,
            [names[i] for i in self._numeric],
            list(output_names) or [f"o{k}" for k in range(len(outputs))],
        )
        if compile_native:
            self.function = native(self.function)
        self._input_shapes = [_shape_of(args[i]) for i in self._numeric]
        self._output_shapes = [o.shape for o in outputs]
        self.inputs, self.outputs, self._buffer, self.evaluate = array_buffer(self.function)
        """One flat column-major array per numeric argument, in order; one per output,
        overwritten by every evaluation; `evaluate()` evaluates the current `inputs` into
        `outputs`."""

    def fresh(self) -> _NumericEvaluator:
        """Another evaluator of the same Function, with its own zeroed buffers."""
        copy = object.__new__(_NumericEvaluator)
        copy.__dict__.update(self.__dict__)
        copy.keep_alive = []
        copy.inputs, copy.outputs, copy._buffer, copy.evaluate = array_buffer(self.function)
        return copy

    def bind_input(self, index: int, array: np.ndarray) -> None:
        """Read input `index` from the caller's `array` from now on (it becomes
        `inputs[index]`): contiguous float64 holding the input's column-major numbers, kept
        alive and in place by the caller."""
        rows, cols = self._input_shapes[index]
        flat = _flat_view(array, rows * cols, f"input {index}")
        self._buffer.set_arg(index, flat.data)
        self.inputs = (*self.inputs[:index], flat, *self.inputs[index + 1 :])

    def bind_output(self, name: str, array: np.ndarray) -> None:
        """Write the output called `name` into the caller's `array` from now on (it becomes
        that entry of `outputs`): contiguous float64 holding the output's column-major
        numbers, kept alive and in place by the caller."""
        index = self.function.index_out(name)
        flat = _flat_view(array, self.function.nnz_out(index), f"output {name!r}")
        self._buffer.set_res(index, flat.data)
        self.outputs = (*self.outputs[:index], flat, *self.outputs[index + 1 :])

    def bind(self, name: str, array: np.ndarray) -> None:
        """`bind_input` of the input called `name` (the formula's parameter name)."""
        self.bind_input(self.function.index_in(name), array)

    def input(self, name: str) -> np.ndarray:
        """The flat column-major array of the input called `name`."""
        return self.inputs[self.function.index_in(name)]

    def output(self, name: str) -> np.ndarray:
        """The flat column-major array of the output called `name`, overwritten by every
        evaluation."""
        return self.outputs[self.function.index_out(name)]

    def __call__(self, args: tuple[Any, ...]) -> Any:
        for k, i in enumerate(self._numeric):
            value = args[i]
            if isinstance(value, np.ndarray) and value.ndim == 2:
                value = value.ravel(order="F")
            self.inputs[k][:] = value
        self.evaluate()
        results = [
            _unpack(array, shape)
            for array, shape in zip(self.outputs, self._output_shapes, strict=True)
        ]
        return tuple(results) if self._is_tuple else results[0]


def _flat_view(array: np.ndarray, size: int, what: str) -> np.ndarray:
    """A flat view of `array`: ValueError naming `what` unless it is contiguous float64 with
    `size` numbers."""
    if array.dtype != np.float64 or not array.flags.c_contiguous or array.size != size:
        raise ValueError(f"{what} needs a contiguous float64 array of {size} numbers, got "
                         f"{array.dtype} of shape {array.shape}")
    return array.reshape(-1)


def _parameter_names(fn: Callable[..., Any], count: int) -> list[str]:
    """The names of `fn`'s first `count` parameters (``a<i>`` past the named ones)."""
    try:
        parameters = list(inspect.signature(fn).parameters.values())
    except (TypeError, ValueError):
        parameters = []
    names = []
    for parameter in parameters:
        if parameter.kind not in (parameter.POSITIONAL_ONLY, parameter.POSITIONAL_OR_KEYWORD):
            break
        names.append(parameter.name)
    return [names[i] if i < len(names) else f"a{i}" for i in range(count)]


def _unpack(array: np.ndarray, shape: tuple[int, int]) -> float | np.ndarray:
    rows, cols = shape
    if rows == 1 and cols == 1:
        return float(array[0])
    if cols == 1:
        return array.copy()
    return array.reshape((rows, cols), order="F").copy()
