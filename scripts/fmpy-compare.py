"""Check an exported driveline FMU with fmpy (an importer no one here wrote):
validate its model description, then simulate it with fmpy.simulate_fmu,
driven by the inputs a rig run recorded (its plant_1khz.csv: the torque
demand and the clamp force each tick, step 1 ms), and compare the signals
with the rig's own trace.

    scripts/fmpy-python.sh scripts/fmpy-compare.py driveline.fmu runs/<run>/plant_1khz.csv

Prints one JSON object: the validation problems and, per signal, the largest
difference relative to the signal's range in the run — through simulate_fmu,
and through fmpy's FMU2Slave with each tick's inputs set exactly.
"""
import csv
import json
import sys

import numpy as np
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

SIGNALS = ["vehicle_accel", "clutch_slip_speed", "engine_speed", "wheel_speed", "shaft_torque"]


def main(fmu, plant_csv):
    problems = validate_fmu(fmu)
    rows = list(csv.reader(open(plant_csv)))
    col = {h.split(" [")[0]: i for i, h in enumerate(rows[0])}
    data = np.array([[float(x) for x in r] for r in rows[1:]])
    t = data[:, col["time"]]
    # What the rig's plant was given each tick: the torque request (the
    # demand; no engine-side limit in these runs) and the applied clamp force.
    demand = data[:, col["sensor_engine_torque_demand"]]
    clamp = data[:, col["clamp_force"]]
    gradient = data[:, col["sensor_road_gradient"]]
    gears = data[:, col["sensor_gear"]].astype(int)
    inputs = np.array(
        list(zip(t, demand, clamp, gradient, gears)),
        dtype=[("time", float), ("engine_torque_demand", float), ("clamp_force", float),
               ("road_gradient", float), ("gear", np.int32)],
    )
    res = simulate_fmu(fmu, fmi_type="CoSimulation", start_time=0.0, stop_time=t[-1],
                       output_interval=t[1] - t[0], input=inputs, output=SIGNALS)
    out = {"problems": problems, "samples": [len(res), len(t)],
           "simulate_fmu": compare({n: res[n] for n in SIGNALS}, data, col),
           "exact_inputs": compare(exact_inputs(fmu, t, demand, clamp, gradient, gears[0]), data, col)}
    print(json.dumps(out))


def compare(fmu_signals, data, col):
    """Per signal: the largest difference from the rig's, absolute and
    relative to the signal's range in the run, and the samples equal bit for bit."""
    out = {}
    for name, values in fmu_signals.items():
        rig = data[:, col[name]]
        n = min(len(rig), len(values))
        diff = np.abs(np.asarray(values[:n]) - rig[:n])
        span = float(rig.max() - rig.min()) or 1.0
        out[name] = {
            "max_abs": float(diff.max()),
            "max_rel_to_range": float(diff.max() / span),
            "bit_equal_samples": int((np.asarray(values[:n]) == rig[:n]).sum()),
        }
    return out


def exact_inputs(fmu, t, demand, clamp, gradient, gear):
    """The same FMU through fmpy's FMU2Slave / FMU3Slave, each tick's
    recorded inputs set exactly (simulate_fmu interpolates them at its own
    communication times), the outputs read before the step as the rig
    records them."""
    from fmpy import extract, read_model_description
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = dict(guid=md.guid, unzipDirectory=extract(fmu),
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="check")
    inputs = [vr["engine_torque_demand"], vr["clamp_force"], vr["road_gradient"]]
    refs = [vr[n] for n in SIGNALS]
    if md.fmiVersion.startswith("3"):
        from fmpy.fmi3 import FMU3Slave
        slave = FMU3Slave(**args)
        slave.instantiate()
        slave.enterInitializationMode(startTime=0.0)
        set_real, get_real, set_int = slave.setFloat64, slave.getFloat64, slave.setInt32
    else:
        from fmpy.fmi2 import FMU2Slave
        slave = FMU2Slave(**args)
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        set_real, get_real, set_int = slave.setReal, slave.getReal, slave.setInteger
    set_real(inputs, [demand[0], clamp[0], gradient[0]])
    set_int([vr["gear"]], [int(gear)])
    slave.exitInitializationMode()
    out = {n: [] for n in SIGNALS}
    h = t[1] - t[0]
    for k in range(len(t)):
        set_real(inputs, [demand[k], clamp[k], gradient[k]])
        for n, v in zip(SIGNALS, get_real(refs)):
            out[n].append(v)
        slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    slave.terminate()
    slave.freeInstance()
    return out


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
