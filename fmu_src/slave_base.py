"""Shared FMI plumbing for the project's pythonfmu slaves (plain Python + math).

Why this layer exists (pythonfmu 0.7.0 behaviour, verified in its C++ wrapper):

* any Python exception escaping a slave method is turned into ``fmi2Fatal``
  and the Python instance is released, after which further calls on the
  instance are unsafe.  So nothing here lets an exception escape: errors are
  logged through the FMI logger and reported by ``do_step`` returning False
  (which pythonfmu maps to ``fmi2Discard``, a non-OK status every importer
  checks);
* ``exitInitializationMode`` cannot return an error status without raising,
  so a configuration error (non-physical parameter, no trim) is logged there
  (the native front of the Linux binary turns a call during which an error
  was logged into ``fmi2Error``, see ``fmu_src/packaging/native_front_c/``), every
  following ``doStep`` fails with the same message, and every output then
  reads NaN with the message logged again: never a number that was not
  computed;
* the FMI logger treats the message as a printf format: ``%`` is escaped;
* FMU state get/set by default saves only registered variables; here the
  complete internal state (model state vector, time, configuration) is saved
  as JSON-friendly types, so rollback replays bit-identically.

The slave scripts import ``ModelSlave as Fmi2Slave`` because pythonfmu's
loader finds the slave class with the regex ``class X(Fmi2Slave):``.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Sequence

from pythonfmu import Fmi2Slave as _Fmi2Slave
from pythonfmu.enums import Fmi2Status

from .fmi_vars import FmuVariable, register_table

__all__ = ["ModelSlave", "escape_log"]


def escape_log(message: str) -> str:
    """Make ``message`` safe for printf-style FMI loggers."""
    return str(message).replace("%", "%%")


class ModelSlave(_Fmi2Slave):
    """Base slave: variable table, phase checks, error handling, full state save.

    Subclasses set ``VARIABLES`` and implement ``_configure()`` (build the
    model from the parameters; raise ValueError on bad input),
    ``_advance(t, h, inputs)`` (return the new internal state and outputs
    without mutating anything) and ``_internal_state()/_restore_internal()``.
    """

    VARIABLES: Sequence[FmuVariable] = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._phase = "instantiated"
        self._config_error = ""
        self._by_attr = {v.slave_attr: v for v in self.VARIABLES}
        self._inputs = [v.slave_attr for v in self.VARIABLES if v.causality == "input"]
        self._outputs = [v.slave_attr for v in self.VARIABLES if v.causality == "output"]
        for var in self.VARIABLES:
            setattr(self, var.slave_attr, var.start if var.start is not None else self._zero(var))
        register_table(self, self.VARIABLES)
        self._index_value_references()

    @staticmethod
    def _zero(var: FmuVariable) -> Any:
        return {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}[var.type]

    # ---- logging -------------------------------------------------------
    def log_error(self, message: str) -> None:
        self.log(escape_log(message), Fmi2Status.error)

    def log_warning(self, message: str) -> None:
        self.log(escape_log(message), Fmi2Status.warning)

    # ---- variable access -----------------------------------------------
    def _set_variable(self, attr: str, value: Any) -> None:
        var = self._by_attr[attr]
        if var.causality == "parameter" and self._phase == "running":
            self.log_error(f"parameter '{var.name}' is fixed: set it before exitInitializationMode "
                           f"(value {value!r} ignored)")
            return
        setattr(self, attr, value)

    def _get_output(self, attr: str) -> Any:
        if self._config_error:
            var = self._by_attr[attr]
            self.log_error(f"output '{var.name}' was not computed ({self._config_error})")
            return math.nan if var.type == "Real" else self._zero(var)
        return getattr(self, attr)

    def _reject_set(self, attr: str, value: Any) -> None:
        var = self._by_attr[attr]
        self.log_error(f"'{var.name}' is an {var.causality} and cannot be set (value {value!r} ignored)")

    # ---- value references ----------------------------------------------
    # pythonfmu turns a Python exception (a KeyError for an unknown value reference, a TypeError for a
    # variable of another type) into fmi2Fatal and releases its Python objects on the spot; an importer
    # that goes on using the instance (a checker's abuse probe, a careless host) then touches freed
    # objects and crashes later, in another call.  So an unknown or mistyped value reference is an
    # error logged here (the native front returns fmi2Error for the call), never an exception.
    # The checks are one frozenset.issuperset per call (the per-step path: an importer's setReal and
    # getReal around every doStep), then the same getter/setter calls as pythonfmu's own loops.
    def _index_value_references(self) -> None:
        by_kind: Dict[str, set] = {}
        for vr, var in self.vars.items():
            by_kind.setdefault(type(var).__name__, set()).add(vr)
        self._vr_sets = {k: frozenset(by_kind.get(k, ())) for k in ("Real", "Integer", "Boolean", "String")}
        self._real_vrs = self._vr_sets["Real"]

    def _rejected(self, vrs, kind: str) -> None:
        ok = self._vr_sets[kind]
        bad = next(vr for vr in vrs if vr not in ok)
        what = (f"a {type(self.vars[bad]).__name__} variable, not {kind}" if bad in self.vars
                else "no variable has it")
        self.log_error(f"value reference {bad} in a {kind} get/set call: {what} (call ignored)")

    def get_real(self, vrs):
        if self._real_vrs.issuperset(vrs):
            v = self.vars
            return [float(v[vr].getter()) for vr in vrs]
        self._rejected(vrs, "Real")
        return [math.nan] * len(vrs)

    def set_real(self, vrs, values):
        if self._real_vrs.issuperset(vrs):
            v = self.vars
            for vr, value in zip(vrs, values):
                v[vr].setter(value)
        else:
            self._rejected(vrs, "Real")

    def get_integer(self, vrs):
        if self._vr_sets["Integer"].issuperset(vrs):
            return super().get_integer(vrs)
        self._rejected(vrs, "Integer")
        return [0] * len(vrs)

    def get_boolean(self, vrs):
        if self._vr_sets["Boolean"].issuperset(vrs):
            return super().get_boolean(vrs)
        self._rejected(vrs, "Boolean")
        return [False] * len(vrs)

    def get_string(self, vrs):
        if self._vr_sets["String"].issuperset(vrs):
            return super().get_string(vrs)
        self._rejected(vrs, "String")
        return [""] * len(vrs)

    def set_integer(self, vrs, values):
        if self._vr_sets["Integer"].issuperset(vrs):
            super().set_integer(vrs, values)
        else:
            self._rejected(vrs, "Integer")

    def set_boolean(self, vrs, values):
        if self._vr_sets["Boolean"].issuperset(vrs):
            super().set_boolean(vrs, values)
        else:
            self._rejected(vrs, "Boolean")

    def set_string(self, vrs, values):
        if self._vr_sets["String"].issuperset(vrs):
            super().set_string(vrs, values)
        else:
            self._rejected(vrs, "String")

    # ---- FMI life cycle ------------------------------------------------
    def enter_initialization_mode(self):
        self._phase = "initialization"

    def exit_initialization_mode(self):
        try:
            self._configure()
        except Exception as exc:  # noqa: BLE001 - must never escape into pythonfmu
            self._config_error = f"{self.modelName}: invalid configuration: {exc}"
            self.log_error(self._config_error)
            self._phase = "error"
            return
        self._phase = "running"

    def terminate(self):
        self._phase = "terminated"

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._config_error:
            self.log_error(self._config_error)
            return False
        if self._phase != "running":
            self.log_error(f"doStep called in state '{self._phase}': call enterInitializationMode and "
                           f"exitInitializationMode first")
            return False
        if not (isinstance(step_size, (int, float)) and math.isfinite(step_size) and step_size > 0.0):
            self.log_error(f"doStep: communication step must be a finite number > 0 s, got {step_size!r}")
            return False
        inputs = [getattr(self, a) for a in self._inputs]
        if not all(map(math.isfinite, inputs)):
            attr, value = next((a, v) for a, v in zip(self._inputs, inputs) if not math.isfinite(v))
            self.log_error(f"doStep at t = {current_time:.6g} s: input '{attr}' is {value!r}; "
                           f"inputs must be finite")
            return False
        try:
            internal, outputs = self._advance(current_time, step_size, inputs)
        except Exception as exc:  # noqa: BLE001
            self.log_error(f"doStep at t = {current_time:.6g} s failed: {type(exc).__name__}: {exc}")
            return False
        if not all(map(math.isfinite, outputs)):
            self.log_error(f"doStep at t = {current_time:.6g} s: the solution became non-finite "
                           f"(diverging model or max_internal_step too large)")
            return False
        self._restore_internal(internal)
        for attr, value in zip(self._outputs, outputs):
            setattr(self, attr, value)
        return True

    # ---- state save/restore ---------------------------------------------
    def _get_fmu_state(self) -> Dict[str, Any]:
        return {"variables": {v.slave_attr: getattr(self, v.slave_attr) for v in self.VARIABLES},
                "phase": self._phase, "config_error": self._config_error,
                "internal": self._internal_state()}

    def _set_fmu_state(self, state: Dict[str, Any]):
        try:
            for attr, value in state["variables"].items():
                setattr(self, attr, value)
            self._phase = state["phase"]
            self._config_error = state["config_error"]
            if state["internal"] is not None:
                self._restore_internal(state["internal"])
        except Exception as exc:  # noqa: BLE001
            self.log_error(f"setFMUstate: not a state of this FMU ({type(exc).__name__}: {exc})")

    # ---- hooks -----------------------------------------------------------
    def _configure(self) -> None:
        raise NotImplementedError

    def _advance(self, t: float, h: float, inputs: List[float]):
        raise NotImplementedError

    def _internal_state(self) -> Any:
        raise NotImplementedError

    def _restore_internal(self, internal: Any) -> None:
        raise NotImplementedError
