"""The controller FMU as a black box: fmpy's low-level FMI 2.0 Co-Simulation calls, buffers prepared once.

Variables are found by name in the FMU's own modelDescription.xml, so any FMU with the same
variable names works (a user's recompiled or re-parameterised one). The step path is three raw
ctypes calls (fmi2SetReal, fmi2DoStep, fmi2GetReal) on numpy buffers: no per-step allocation
and no Python list conversion.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import extract, platform, platform_tuple, sharedLibraryExtension
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

# FmuError and parameter_items live with the parameter check (which must not import this module, the ctypes
# side of the FMU); they are re-used here, not re-exported for others.
from cosim.core.parameters import FmuError, check_parameters, check_value, parameter_items, read_description
from cosim.shared.signals import deferred_signals

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


@dataclass
class FmuLog:
    """Messages the FMU sent through the logger callback (instance, status, category, message)."""

    records: list[tuple[str, str, str, str]] = field(default_factory=list)

    def last(self, n: int = 5) -> str:
        return "; ".join(f"[{s}] {m}" for _, s, _, m in self.records[-n:])


def _vr_array(vrs: Sequence[int]) -> np.ndarray:
    return np.ascontiguousarray(vrs, dtype=np.uint32)


@dataclass(frozen=True)
class ExtractedFmu:
    """An FMU read, checked and unpacked once, for many instances in turn (a worker process's runs).

    The owner removes the folder with `remove()`; instances made from it leave it in place.
    """

    path: Path
    model_description: Any
    unzip_dir: str
    stamp: tuple[int, int]   # (size, mtime_ns) of the archive when it was unpacked

    @classmethod
    def of(cls, fmu_path: Path | str, model_description: Any = None) -> "ExtractedFmu":
        """`model_description`: the FMU's, when the caller has read it already (cosim.core.parameters).
        A broken archive or a missing binary is an FmuError, and no unpacked copy is left behind."""
        fmu_path = Path(fmu_path)
        md = model_description or read_description(fmu_path)
        if md.coSimulation is None:
            raise FmuError(f"FMU {fmu_path} does not support Co-Simulation")
        with deferred_signals():  # the unpacked copy is always known, so that it is removed on failure
            unzip_dir = tempfile.mkdtemp(prefix="muscle-controller-fmu-")
        try:
            _unpack(fmu_path, md, unzip_dir)
            st = fmu_path.stat()
        except BaseException as exc:  # also an interrupt
            with deferred_signals():
                shutil.rmtree(unzip_dir, ignore_errors=True)
            if isinstance(exc, FmuError) or not isinstance(exc, Exception):
                raise
            raise FmuError(f"FMU {fmu_path} cannot be loaded: {type(exc).__name__}: {exc}") from None
        return cls(fmu_path, md, unzip_dir, (st.st_size, st.st_mtime_ns))

    def binary(self) -> Path:
        return _binary_path(self.model_description, self.unzip_dir)

    def is_current(self) -> bool:
        """False once the archive on disk changed (rebuilt): unpack it again."""
        try:
            st = self.path.stat()
        except OSError:
            return False
        return (st.st_size, st.st_mtime_ns) == self.stamp

    def remove(self) -> None:
        with deferred_signals():
            shutil.rmtree(self.unzip_dir, ignore_errors=True)


def _binary_path(md: Any, unzip_dir: str) -> Path:
    return Path(unzip_dir, "binaries", platform_tuple if md.fmiVersion.startswith("3") else platform,
                md.coSimulation.modelIdentifier + sharedLibraryExtension)


def _unpack(fmu_path: Path, md: Any, unzip_dir: str) -> None:
    try:
        extract(str(fmu_path), unzipdir=unzip_dir)
    except Exception as exc:  # a CRC-corrupt member, an illegal path, a truncated archive
        raise FmuError(f"FMU {fmu_path} cannot be unpacked: {exc}") from None
    binary = _binary_path(md, unzip_dir)
    if not binary.is_file():
        present = sorted(p.name for p in Path(unzip_dir, "binaries").glob("*")) or ["none"]
        raise FmuError(f"FMU {fmu_path} has no binary for this platform ({binary.relative_to(unzip_dir)} "
                       f"is missing; platforms in the FMU: {', '.join(present)})")


class ControllerFmu:
    """One instance of a controller FMU, driven with prepared value-reference and value buffers.

    With `extracted`, the FMU's model description and unpacked files are reused (and not removed on close).
    """

    def __init__(self, fmu_path: Path | str, instance_name: str = "controller", logging_on: bool = False,
                 model_description: Any = None, extracted: ExtractedFmu | None = None) -> None:
        """`model_description`: the FMU's, when the caller has read it already (cosim.core.parameters)."""
        fmu_path = Path(fmu_path)
        self._owns_files = extracted is None
        files = extracted or ExtractedFmu.of(fmu_path, model_description)
        self.model_description = md = files.model_description
        self.variables = {v.name: v for v in md.modelVariables}
        self.log = FmuLog()
        self._instantiated = False
        self._unzip_dir = files.unzip_dir
        try:
            self._instantiate(fmu_path, md, files.binary(), instance_name, logging_on)
        except BaseException as exc:  # also an interrupt: no unpacked copy of ours may be left behind
            self._cleanup_files()
            if isinstance(exc, FmuError) or not isinstance(exc, Exception):
                raise
            raise FmuError(f"FMU {fmu_path} cannot be loaded: {type(exc).__name__}: {exc}") from None

    def _instantiate(self, fmu_path: Path, md: Any, binary: Path, instance_name: str, logging_on: bool) -> None:
        self._callbacks = self._make_callbacks()
        cwd = os.getcwd()
        try:
            self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzip_dir,
                                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        except Exception as exc:  # dlopen of a bad shared library, missing FMI functions
            raise FmuError(f"FMU {fmu_path}: its binary {binary.name} cannot be loaded: {exc}") from None
        finally:
            os.chdir(cwd)   # fmpy loads the library from inside its folder and does not return on failure
        try:
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception as exc:
            raise FmuError(f"fmi2Instantiate failed: {exc}; FMU log: {self.log.last()}") from None
        self._instantiated = True
        self._c = self._fmu.component
        # The step path uses its own function objects without argtypes, called with ctypes objects
        # prepared once: ctypes then skips per-argument conversion, which halves the cost of a call.
        # (dlopen of the same path returns the library fmpy already loaded.)
        step_lib = ctypes.CDLL(self._fmu.dll._name)
        self._set_real, self._get_real, self._do_step = (step_lib.fmi2SetReal, step_lib.fmi2GetReal,
                                                         step_lib.fmi2DoStep)
        for function in (self._set_real, self._get_real, self._do_step):
            function.restype = ctypes.c_int
        self._c_arg = ctypes.c_void_p(self._c)
        self._no_set_prior = ctypes.c_int(1)
        self._in_vr = self._out_vr = None

    # -- callbacks -----------------------------------------------------------------------------
    def _make_callbacks(self) -> fmi2CallbackFunctions:
        log = self.log

        def logger(env, instance, status, category, message):  # noqa: ANN001 - C callback
            log.records.append(((instance or b"").decode(errors="replace"), _STATUS.get(status, str(status)),
                                (category or b"").decode(errors="replace"), (message or b"").decode(errors="replace")))

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
        try:  # fmpy's C proxy formats the variadic message before it reaches Python
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # pragma: no cover - the proxy ships with fmpy's wheels
            pass
        return callbacks

    # -- names and value references ------------------------------------------------------------
    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise FmuError(f"the FMU has no variable '{name}'") from None

    def names(self, prefix: str, causality: str | None = None) -> list[str]:
        """Variable names starting with `prefix`, in model-description order."""
        return [v.name for v in self.model_description.modelVariables
                if v.name.startswith(prefix) and (causality is None or v.causality == causality)]

    def _call(self, function: str, *args: Any) -> None:
        """A raw FMI call (fmpy set its ctypes signature) whose status is checked here, with the FMU's log."""
        self._check(getattr(self._fmu.dll, function)(*args), function)

    def _check(self, status: int, call: str) -> None:
        if status > 1:
            raise FmuError(f"{call} returned {_STATUS.get(status, status)}; FMU log: {self.log.last()}")

    # -- lifecycle -----------------------------------------------------------------------------
    def initialize(self, start_time: float, parameters: Mapping[str, Any],
                   input_names: Sequence[str], initial_inputs: np.ndarray, output_names: Sequence[str]) -> None:
        """Set parameters and initial inputs, initialize, and prepare the step buffers."""
        self._call("fmi2SetupExperiment", self._c, 0, 0.0, start_time, 0, 0.0)
        self._call("fmi2EnterInitializationMode", self._c)
        for name, value in parameters.items():
            self.set_parameter(name, value)
        self._in_vr = _vr_array([self.vr(n) for n in input_names])
        self._out_vr = _vr_array([self.vr(n) for n in output_names])
        self._in_values = np.zeros(len(input_names))
        self._out_values = np.zeros(len(output_names))
        self._in_vr_p = self._in_vr.ctypes.data_as(ctypes.POINTER(ctypes.c_uint32))
        self._out_vr_p = self._out_vr.ctypes.data_as(ctypes.POINTER(ctypes.c_uint32))
        self._in_p = self._in_values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._out_p = self._out_values.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        self._n_in = ctypes.c_size_t(len(input_names))
        self._n_out = ctypes.c_size_t(len(output_names))
        self.set_inputs(initial_inputs)
        self._call("fmi2ExitInitializationMode", self._c)

    def set_parameter(self, name: str, value: Any) -> None:
        """Set one parameter, checked first by name, type and range against the model description
        (cosim.core.parameters: no coercion; an enumeration-like parameter also by item name)."""
        var = self.variables.get(name)
        if var is None:
            check_parameters(self.model_description, {name: value})   # raises, naming the closest parameter
        value = check_value(var, value, f"FMU parameter '{name}'")
        vr = [var.valueReference]
        try:
            if var.type == "Real":
                self._fmu.setReal(vr, [value])
            elif var.type in ("Integer", "Enumeration"):
                self._fmu.setInteger(vr, [value])
            elif var.type == "Boolean":
                self._fmu.setBoolean(vr, [value])
            elif var.type == "String":
                self._fmu.setString(vr, [value])
        except Exception as exc:
            raise FmuError(f"setting parameter '{name}' = {value!r} failed: {exc}; FMU log: {self.log.last()}") from None

    # -- the step path ---------------------------------------------------------------------------
    @property
    def inputs(self) -> np.ndarray:
        """The input buffer, in `input_names` order: fill it in place, then call `set_inputs()`."""
        return self._in_values

    def set_inputs(self, values: np.ndarray | None = None) -> None:
        """fmi2SetReal of all inputs: `values`, or the input buffer as filled in place."""
        if values is not None:
            self._in_values[:] = values
        status = self._set_real(self._c_arg, self._in_vr_p, self._n_in, self._in_p)
        if status > 1:
            self._check(status, "fmi2SetReal")

    def do_step(self, t: float, h: float) -> np.ndarray:
        """fmi2DoStep(t, h), then the outputs (a view on the prepared buffer: copy to keep)."""
        status = self._do_step(self._c_arg, ctypes.c_double(t), ctypes.c_double(h), self._no_set_prior)
        if status > 1:
            self._check(status, f"fmi2DoStep(t={t:.6f}, h={h})")
        return self.get_outputs()

    def get_outputs(self) -> np.ndarray:
        status = self._get_real(self._c_arg, self._out_vr_p, self._n_out, self._out_p)
        if status > 1:
            self._check(status, "fmi2GetReal")
        return self._out_values

    def step_functions(self) -> tuple[tuple[int, int, int], int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The step path for compiled callers (cosim/core/compiled_loop.py), after `initialize`: the addresses of
        fmi2SetReal, fmi2DoStep and fmi2GetReal, the component, and the input and output value references and
        buffers (those `set_inputs` and `get_outputs` use)."""
        address = lambda f: ctypes.cast(f, ctypes.c_void_p).value       # noqa: E731
        return ((address(self._set_real), address(self._do_step), address(self._get_real)), int(self._c_arg.value),
                self._in_vr, self._in_values, self._out_vr, self._out_values)

    def close(self) -> None:
        with deferred_signals():  # an interrupt must not leave the instance or its unpacked copy behind
            self._close()

    def _close(self) -> None:
        if self._instantiated:
            try:
                self._fmu.dll.fmi2Terminate(self._c)
            except Exception:
                pass  # terminating an instance in the error state may fail; freeing must still happen
            try:
                self._fmu.freeInstance()
            except Exception:
                pass
            self._instantiated = False
        self._cleanup_files()

    def _cleanup_files(self) -> None:
        if self._owns_files:
            with deferred_signals():
                shutil.rmtree(self._unzip_dir, ignore_errors=True)

    def __enter__(self) -> "ControllerFmu":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
