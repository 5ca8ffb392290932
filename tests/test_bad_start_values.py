"""Issue 29 item 2: a start value the FMU rejects makes the call that sees it return fmi2Error.

Through FMPy on ``pilotfmu build --pilot upper-body --subject ...``: ``simulate_fmu`` with
``start_values={'pilot_stature': -1}`` or ``{'pilot_mass': 0}`` raises at ``fmi2ExitInitializationMode``
(status fmi2Error), and every parameter of every FMU the project builds (each pilot model and the vehicle),
set to NaN, does the same; the outputs of such an instance are never a number that was not computed
(``fmi2GetReal`` returns fmi2Error, the value NaN).  Linux: the native front turns a call during which the
slave logged an error into fmi2Error (``fmu_src/packaging/native_front_c/pythonfmu_front.c``).  The project's C FMUs
(ROM FMI 2.0 and 3.0, SSP gearing and excitation) reject every bad parameter value at the set call itself.
"""
import math

import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from couplings.cosim.build import FmuConfig, build_fmus
from fmu_src.packaging.c_compiler import find_compiler
from fmu_src.pilot.models import MODEL_NAMES

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs gcc (Debian package gcc) for the native front")

SUBJECT = "age=34,gender=male,stature=1.783,mass=84"
PILOTS = (*MODEL_NAMES, "upper-body")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """{label: (path, unzip dir, model description)} of the pilot FMU of every model and the vehicle FMU."""
    out = {}
    for model in PILOTS:
        config = FmuConfig(pilot_model=model, subject=SUBJECT if model == "upper-body" else None)
        names = ("PilotBiomechanics", "HeaveConingVehicle") if model == PILOTS[0] else ("PilotBiomechanics",)
        built = build_fmus(tmp_path_factory.mktemp(f"fmus_{model}"), names=names, config=config)
        for name, path in built.items():
            label = f"{name}[{model}]" if name == "PilotBiomechanics" else name
            out[label] = (path, extract(str(path)), read_model_description(str(path)))
    return out


def _parameters():
    from couplings.cosim.build import _table
    cases = []
    for model in PILOTS:
        config = FmuConfig(pilot_model=model, subject=SUBJECT if model == "upper-body" else None)
        for name, build in config.builds().items():
            if name == "HeaveConingVehicle" and model != PILOTS[0]:
                continue
            label = f"{name}[{model}]" if name == "PilotBiomechanics" else name
            cases += [(label, v.name) for v in _table(name, build) if v.causality == "parameter" and v.type == "Real"]
    return cases


def _status(exc_info):
    return exc_info.value.status


@pytest.mark.parametrize("label, parameter", _parameters())
def test_every_parameter_set_to_nan_fails_exit_initialization_with_an_error(fmus, label, parameter):
    path, unzip, md = fmus[label]
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"{label}-{parameter}")
    slave.instantiate(loggingOn=False)
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setReal([vr[parameter]], [math.nan])
        with pytest.raises(FMICallException) as info:
            slave.exitInitializationMode()
        assert _status(info) == 3, f"{label}: {parameter} = NaN: fmi2ExitInitializationMode status {_status(info)}"
        with pytest.raises(FMICallException) as info:
            slave.getReal(outputs)
        assert _status(info) == 3, f"{label}: fmi2GetReal after a failed initialisation: status {_status(info)}"
    finally:
        slave.freeInstance()


@pytest.mark.parametrize("start", [{"pilot_stature": -1}, {"pilot_mass": 0}])
def test_issue_call_simulate_fmu_on_the_upper_body_fmu_raises_at_exit_initialization(fmus, start):
    path = fmus["PilotBiomechanics[upper-body]"][0]
    with pytest.raises(FMICallException) as info:
        simulate_fmu(str(path), start_values=start, stop_time=0.002, step_size=0.001)
    assert info.value.function == "fmi2ExitInitializationMode" and _status(info) == 3


def test_good_start_values_still_run(fmus):
    path = fmus["PilotBiomechanics[upper-body]"][0]
    result = simulate_fmu(str(path), start_values={"pilot_mass": 84.0}, stop_time=0.002, step_size=0.001)
    assert len(result) == 3 and all(math.isfinite(v) for row in result for v in list(row))


@pytest.fixture(scope="module")
def c_fmus(tmp_path_factory):
    """The project's C FMUs: ROM FMUs (FMI 2.0 and 3.0) of the pilot and vehicle, the SSP gearing and excitation."""
    from couplings import rom as R
    from couplings.cosim.master import Excitation
    from couplings.ssp.blocks import build_excitation_fmu, build_gain_fmu

    d = tmp_path_factory.mktemp("c_fmus")
    pilot, vehicle = R.pilot_rom("2dof", "aresi-10pct"), R.vehicle_rom("puma")
    return {"PilotRom": R.write_fmu(pilot, d / "PilotRom.fmu"), "VehicleRom": R.write_fmu(vehicle, d / "VehicleRom.fmu"),
            "PilotRom3": R.write_fmu3(pilot, d / "PilotRom3.fmu"), "VehicleRom3": R.write_fmu3(vehicle, d / "VehicleRom3.fmu"),
            "BounceGearing": build_gain_fmu(d / "BounceGearing.fmu", 0.3),
            "BounceExcitation": build_excitation_fmu(d / "BounceExcitation.fmu",
                                                     Excitation("collective_pulse", 0.005, 0.0, 0.05), 1.0)}


def _bad_value(var):
    """NaN for a real parameter; one above its max (or -1) for an integer one."""
    if var.type in ("Real", "Float64"):
        return math.nan
    return int(var.max) + 1 if var.max is not None else -1


@pytest.mark.parametrize("name", ["PilotRom", "VehicleRom", "PilotRom3", "VehicleRom3", "BounceGearing",
                                  "BounceExcitation"])
def test_every_parameter_of_the_c_fmus_rejects_a_bad_value_with_an_error(c_fmus, name):
    """The C FMUs check a value when it is set: the fmi2Set/fmi3Set call returns the error status."""
    from fmpy.fmi3 import FMU3Slave

    path = c_fmus[name]
    md, unzip = read_model_description(str(path)), extract(str(path))
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    assert params
    for var in params:
        cls = FMU3Slave if md.fmiVersion == "3.0" else FMU2Slave
        slave = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=f"{name}-{var.name}")
        slave.instantiate()
        try:
            if md.fmiVersion == "2.0":
                slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            value = _bad_value(var)
            setter = {"Real": "setReal", "Float64": "setFloat64", "Integer": "setInteger",
                      "Int64": "setInt64", "Enumeration": "setInteger"}[var.type]
            with pytest.raises(FMICallException) as info:
                getattr(slave, setter)([var.valueReference], [value])
                slave.exitInitializationMode()
            assert _status(info) == 3, f"{name}.{var.name} = {value}: status {_status(info)}"
        finally:
            slave.freeInstance()


@pytest.mark.parametrize("label", ["PilotBiomechanics[2dof]", "PilotBiomechanics[upper-body]", "HeaveConingVehicle"])
def test_unknown_or_mistyped_value_reference_is_an_error_and_the_instance_stays_usable(fmus, label):
    """pythonfmu made these fmi2Fatal and released its Python objects; further calls then crashed the
    importer at random (``pilotfmu check``'s C host on the table2-1 upper-body FMU, 7 runs in 9)."""
    path, unzip, md = fmus[label]
    reals = [v for v in md.modelVariables if v.type == "Real"]
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    unknown = max(v.valueReference for v in md.modelVariables) + 1000
    messages = []
    from fmu_src.fmpy_logger import instance_callbacks, release
    callbacks, key = instance_callbacks(lambda status, category, message: messages.append(message.decode()))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"{label}-vr")
    slave.instantiate(loggingOn=True, callbacks=callbacks)
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for call in (lambda: slave.setReal([unknown], [1.0]), lambda: slave.getReal([unknown]),
                     lambda: slave.getBoolean([reals[0].valueReference]),
                     lambda: slave.setInteger([reals[0].valueReference], [1])):
            with pytest.raises(FMICallException) as info:
                call()
            assert _status(info) == 3, f"{label}: status {_status(info)} (3 = fmi2Error; 4 = fmi2Fatal)"
        assert any(f"value reference {unknown}" in m and "no variable has it" in m for m in messages), messages
        assert any("a Real variable, not Boolean" in m for m in messages), messages
        for n in range(20):               # still a working instance
            slave.doStep(n * 1e-3, 1e-3)
        assert all(math.isfinite(v) for v in slave.getReal(outputs))
    finally:
        slave.freeInstance()
        release(key)
