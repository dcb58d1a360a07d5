"""Drive MuscleController.fmu through fmpy's low-level FMI 2.0 API, by variable name, with a logger
that captures every message (for tests, and for anyone who needs raw status codes).

    from tests.fmu_driver import FmuDriver, unpack
    d = FmuDriver(fmu_path)                      # instantiated (Instantiated state)
    d.set({"mode": "posture", "posture.kp.neck.rotation": 5.0})
    d.initialize(inputs={"joint.neck.rotation": 0.1})
    d.set({"joint.neck.rotation": 0.2}); d.step(0.0, 0.001)
    a = d.activations()                          # numpy array, muscle-table order
    d.status_of_last_call, d.messages            # raw fmi2Status, [LogMessage]
    d.free()

Every call returns the fmi2Status (0 OK ... 3 Error) instead of raising, so error paths can be
tested; an FMI 3.0 FMU gets an FmuDriver3 with the same methods, which translates the FMI 2.0 names
(call("GetReal", ...) is fmi3GetFloat64, "SetupExperiment" is kept for fmi3EnterInitializationMode), so
one test runs against both FMUs; `check=True` (the default for the convenience methods) raises `FmuError` with the
captured messages when the status is not OK. Enumerated parameters (mode, ...) accept item names.
"""
from __future__ import annotations

import atexit
import ctypes
import os
import re
import shutil
import tempfile
from ctypes import byref, c_char_p, c_void_p
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
from fmpy import extract, read_model_description

from cosim.core.parameters import parameter_items
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CoSimulation, free)
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

OK, WARNING, DISCARD, ERROR, FATAL = range(5)

_UNPACKED: dict[str, tuple[str, Any]] = {}


def _cleanup() -> None:
    for directory, _ in _UNPACKED.values():
        shutil.rmtree(directory, ignore_errors=True)


atexit.register(_cleanup)


def unpack(fmu_path: Path | str) -> tuple[str, Any]:
    """Extract the FMU once per process; returns (directory, model description)."""
    key = str(Path(fmu_path).resolve())
    if key not in _UNPACKED:
        directory = extract(key, unzipdir=tempfile.mkdtemp(prefix="muscle_fmu_"))
        _UNPACKED[key] = (directory, read_model_description(directory))
    return _UNPACKED[key]


@dataclass
class LogMessage:
    instance_name: str
    status: int
    category: str
    text: str
    environment: int | None


class FmuError(RuntimeError):
    pass


class FmuDriver:
    """One FMU instance. `resource_location=None` passes NULL; the default is the unpacked
    FMU's resources directory as a file URI. `environment` is passed as componentEnvironment."""

    DEFAULT = object()
    fmi_version = 2
    step_state = "Step Complete"          # the state after initialization, as the FMU's messages name it
    _CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int, "String": c_char_p}
    _BYTE = ctypes.c_char                 # fmi2Byte

    def __new__(cls, fmu_path: Path | str, *args: Any, **kwargs: Any) -> "FmuDriver":
        if cls is FmuDriver and (kwargs.get("unpacked") or unpack(fmu_path))[1].fmiVersion.startswith("3"):
            cls = FmuDriver3
        return super().__new__(cls)

    def fn(self, name: str) -> str:
        """The standard's name of a function, as the FMU's messages give it: fn("DoStep") = "fmi2DoStep"."""
        return f"fmi{self.fmi_version}{name}"

    def _api_type(self, type_name: str) -> str:
        return "Integer" if type_name == "Enumeration" else type_name

    def type_name(self, fmi2_type: str) -> str:
        """The standard's spelling of an FMI 2.0 type name: type_name("Real") = "Float64" in FMI 3.0."""
        return self._api_type(fmi2_type)

    def _describe(self, fmu_path: Path | str, unpacked: tuple[str, Any] | None) -> None:
        self.directory, self.md = unpacked or unpack(fmu_path)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.vr = {name: v.valueReference for name, v in self.variables.items()}
        # the per-muscle outputs (activation.dynamics and activation.tau_* are parameters)
        self.activation_names = [v.name for v in self.md.modelVariables
                                 if v.name.startswith("activation.") and v.causality == "output"]
        self.messages: list[LogMessage] = []
        self.status_of_last_call = OK

    def __init__(self, fmu_path: Path | str, instance_name: str = "muscle_controller",
                 resource_location: Any = DEFAULT, logging_on: bool = False, environment: int | None = 0x5EED,
                 null_logger: bool = False, unpacked: tuple[str, Any] | None = None) -> None:
        self._describe(fmu_path, unpacked)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.directory,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
        self._callbacks = fmi2CallbackFunctions()
        if not null_logger:
            self._logger = fmi2CallbackLoggerTYPE(self._log)
            self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks.componentEnvironment = environment
        if resource_location is FmuDriver.DEFAULT:
            resource_location = Path(self.directory, "resources").as_uri()
        self._name_buffer = ctypes.create_string_buffer(instance_name.encode())
        component = self.fmu.fmi2Instantiate(
            self._name_buffer, fmi2CoSimulation, self.md.guid.encode(),
            None if resource_location is None else str(resource_location).encode(),
            byref(self._callbacks), 0, 1 if logging_on else 0)
        self._adopt(component, "fmi2Instantiate")

    def _adopt(self, component: Any, function: str) -> None:
        if not component:
            text = "; ".join(m.text for m in self.messages)
            self.fmu.freeLibrary()
            raise FmuError(f"{function} returned NULL: {text}")
        self.fmu.component = component
        self.component = component
        self._freed = False

    # ------------------------------------------------------------------ plumbing
    def _log(self, env, name, status, category, message) -> None:
        # Messages are printf formats (a literal % arrives doubled); undo that for readability.
        text = (message or b"").decode(errors="replace").replace("%%", "%")
        self.messages.append(LogMessage((name or b"").decode(errors="replace"), int(status),
                                        (category or b"").decode(errors="replace"), text, env))

    def call(self, function: str, *args, check: bool = False) -> int:
        """Call fmi2<function> on this instance; returns the status (raises only with check)."""
        return self._invoke(self.fn(function), args, check)

    def _invoke(self, name: str, args: tuple, check: bool) -> int:
        try:
            status = getattr(self.fmu, name)(self.component, *args)
        except FMICallException as e:
            status = e.status
        self.status_of_last_call = OK if status is None else int(status)
        if check and self.status_of_last_call != OK:
            raise FmuError(f"{name} returned {self.status_of_last_call}: "
                           + "; ".join(m.text for m in self.messages[-5:]))
        return self.status_of_last_call

    def errors(self) -> list[str]:
        return [m.text for m in self.messages if m.status >= ERROR]

    def clear_messages(self) -> None:
        self.messages.clear()

    def _type(self, name: str) -> str:
        return self.variables[name].type

    def encode(self, name: str, value: Any) -> Any:
        if isinstance(value, str) and self.variables[name].type != "String":
            return parameter_items(self.variables[name])[value]  # mode = "posture"
        return value

    # ------------------------------------------------------------------ values
    def set(self, values: dict[str, Any], check: bool = True) -> int:
        """Set variables by name (grouped by type, in the given order)."""
        groups: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in values.items():
            t = self._api_type(self._type(name))
            vrs, vals = groups.setdefault(t, ([], []))
            vrs.append(self.vr[name])
            vals.append(self.encode(name, value))
        status = OK
        for t, (vrs, vals) in groups.items():
            status = max(status, self.set_raw(t, vrs, vals, check=check))
        return status

    def set_raw(self, type_name: str, vrs: Iterable[int], values: Iterable[Any], check: bool = False) -> int:
        vrs = list(vrs)
        values = list(values)
        n = len(vrs)
        vr_array = (ctypes.c_uint * n)(*vrs)
        t = self._api_type(type_name)
        ctype = self._CTYPES[t]
        if ctype is c_char_p:
            values = [None if x is None else str(x).encode() for x in values]
        elif ctype is ctypes.c_double:
            values = [float(x) for x in values]
        else:
            values = [int(bool(x)) if t == "Boolean" else int(x) for x in values]
        return self.call("Set" + t, vr_array, n, (ctype * n)(*values), check=check)

    def get_raw(self, type_name: str, vrs: Iterable[int]) -> tuple[int, list[Any]]:
        vrs = list(vrs)
        n = len(vrs)
        vr_array = (ctypes.c_uint * n)(*vrs)
        t = self._api_type(type_name)
        arr = (self._CTYPES[t] * n)()
        status = self.call("Get" + t, vr_array, n, arr)
        values = list(arr)
        if t == "String":
            values = [None if x is None else x.decode() for x in values]
        if t == "Boolean":
            values = [bool(x) for x in values]
        return status, values

    def get(self, name: str) -> Any:
        status, values = self.get_raw(self._type(name), [self.vr[name]])
        if status != OK:
            raise FmuError(f"get {name}: status {status}: " + "; ".join(self.errors()[-3:]))
        return values[0]

    def get_reals(self, names: list[str]) -> np.ndarray:
        status, values = self.get_raw("Real", [self.vr[n] for n in names])
        if status != OK:
            raise FmuError(f"get reals: status {status}: " + "; ".join(self.errors()[-3:]))
        return np.array(values, dtype=np.float64)

    def activations(self) -> np.ndarray:
        return self.get_reals(self.activation_names)

    # ------------------------------------------------------------------ lifecycle
    def initialize(self, start_time: float = 0.0, inputs: dict[str, Any] | None = None,
                   parameters: dict[str, Any] | None = None, check: bool = True) -> int:
        if parameters:
            self.set(parameters)
        self.call("SetupExperiment", 0, 0.0, start_time, 0, 0.0, check=check)
        if inputs:
            self.set(inputs)
        self.call("EnterInitializationMode", check=check)
        return self.call("ExitInitializationMode", check=check)

    def step(self, t: float, h: float, check: bool = True) -> int:
        return self.call("DoStep", t, h, 1, check=check)

    def get_state(self) -> c_void_p:
        state = c_void_p()
        self.call("GetFMUstate", byref(state), check=True)
        return state

    def set_state(self, state: c_void_p, check: bool = True) -> int:
        return self.call("SetFMUstate", state, check=check)

    def free_state(self, state: c_void_p) -> None:
        self.call("FreeFMUstate", byref(state), check=True)

    def serialize(self, state: c_void_p) -> bytes:
        size = ctypes.c_size_t()
        self.call("SerializedFMUstateSize", state, byref(size), check=True)
        buffer = (self._BYTE * size.value)()
        self.call("SerializeFMUstate", state, buffer, size, check=True)
        return bytes(buffer)

    def deserialize(self, data: bytes, check: bool = True) -> tuple[int, c_void_p]:
        state = c_void_p()
        buffer = (self._BYTE * max(len(data), 1)).from_buffer_copy(data.ljust(1, b"\0"))
        status = self.call("DeSerializeFMUstate", buffer, len(data), byref(state), check=check)
        return status, state

    def reset(self) -> int:
        return self.call("Reset", check=True)

    def terminate(self) -> int:
        return self.call("Terminate", check=True)

    def free(self) -> None:
        if not self._freed:
            getattr(self.fmu, self.fn("FreeInstance"))(self.component)
            self.fmu.freeLibrary()
            self._freed = True

    def __enter__(self) -> "FmuDriver":
        return self

    def __exit__(self, *exc) -> None:
        self.free()


class FmuDriver3(FmuDriver):
    """The same driver for the FMI 3.0 FMU: FMI 2.0 function and type names are translated, so a test
    written against FmuDriver runs unchanged. `resource_location` defaults to the resources directory as
    a path with a trailing separator (FMI 3.0 resourcePath)."""

    fmi_version = 3
    step_state = "Step Mode"
    _CTYPES = {"Float64": ctypes.c_double, "Int32": ctypes.c_int32, "Boolean": ctypes.c_bool, "String": c_char_p}
    _BYTE = ctypes.c_uint8                # fmi3Byte
    _TYPES = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32"}
    _NAMES = {"GetFMUstate": "GetFMUState", "SetFMUstate": "SetFMUState", "FreeFMUstate": "FreeFMUState",
              "SerializedFMUstateSize": "SerializedFMUStateSize", "SerializeFMUstate": "SerializeFMUState",
              "DeSerializeFMUstate": "DeserializeFMUState"}
    _VALUES = re.compile(r"(Get|Set)(Float64|Int32|Boolean|String|Real|Integer)")

    def __init__(self, fmu_path: Path | str, instance_name: str = "muscle_controller",
                 resource_location: Any = FmuDriver.DEFAULT, logging_on: bool = False,
                 environment: int | None = 0x5EED, null_logger: bool = False,
                 unpacked: tuple[str, Any] | None = None, event_mode_used: bool = False,
                 early_return_allowed: bool = False) -> None:
        self._describe(fmu_path, unpacked)
        self.instance_name = instance_name
        self.environment = environment
        self._experiment: tuple = (0, 0.0, 0.0, 0, 0.0)   # what fmi3EnterInitializationMode gets
        self._step_results = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()]
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.directory,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
        self._logger = fmi3LogMessageCallback() if null_logger else fmi3LogMessageCallback(self._log3)
        self._intermediate = fmi3IntermediateUpdateCallback()
        if resource_location is FmuDriver.DEFAULT:
            resource_location = os.path.join(self.directory, "resources") + os.sep
        self._name_buffer = ctypes.create_string_buffer(instance_name.encode())
        component = self.fmu.fmi3InstantiateCoSimulation(
            self._name_buffer, self.md.guid.encode(),
            None if resource_location is None else str(resource_location).encode(),
            False, logging_on, event_mode_used, early_return_allowed, None, 0, environment, self._logger,
            self._intermediate)
        self._adopt(component, "fmi3InstantiateCoSimulation")

    def _log3(self, env, status, category, message) -> None:
        # FMI 3.0 messages are plain text and carry no instance name: the environment tells the instance.
        self.messages.append(LogMessage(self.instance_name, int(status), (category or b"").decode(errors="replace"),
                                        (message or b"").decode(errors="replace"), env))

    def _api_type(self, type_name: str) -> str:
        return self._TYPES.get(type_name, type_name)

    @property
    def last_step(self) -> dict[str, Any]:
        """The results of the last fmi3DoStep: eventHandlingNeeded, terminateSimulation, earlyReturn,
        lastSuccessfulTime."""
        keys = ("eventHandlingNeeded", "terminateSimulation", "earlyReturn", "lastSuccessfulTime")
        return {k: r.value for k, r in zip(keys, self._step_results)}

    def call(self, function: str, *args, check: bool = False) -> int:
        """Call the FMI 3.0 function for an FMI 2.0 name (or an FMI 3.0 one)."""
        if function == "SetupExperiment":     # FMI 3.0 passes these to fmi3EnterInitializationMode
            self._experiment = args
            self.status_of_last_call = OK
            return OK
        values = self._VALUES.fullmatch(function)
        if values:
            function = values.group(1) + self._api_type(values.group(2))
            if len(args) == 3:                # FMI 2.0 arguments: nValues = nValueReferences (scalars)
                args = (*args, args[1])
        elif function == "EnterInitializationMode":
            args = self._experiment
        elif function == "DoStep":
            args = (*args, *[byref(r) for r in self._step_results])
        return self._invoke("fmi3" + self._NAMES.get(function, function), args, check)
