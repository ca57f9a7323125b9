"""FMPy's side of tests/fmu.rs: loads rollplant's FMU with FMPy and answers in JSON.

Usage: fmu_check.py MODE < request.json, MODE one of
  validate   {fmu}                                    -> {problems}
  simulate   {fmu, stop, step, bar_mode, speed, times, angles}
                                                      -> {time, outputs: {name: [..]}}
  state      {fmu, stop, step, bar_mode, speed, times, angles, save_at}
                                                      -> {first, again}  (outputs after save_at)
  instances  {fmu, n}                                 -> {rss_kb: [...]} after each instance
  bad_step   {fmu, step}                              -> {raised, messages}
"""
import contextlib
import gc
import json
import sys

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu


def float_outputs(md):
    return [v for v in md.modelVariables if v.causality == "output" and v.type == "Float64"]


def slave(fmu, name="rollplant", log=None):
    md = read_model_description(fmu)
    unzipdir = extract(fmu)
    s = FMU3Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    s.instantiate(logMessage=log)
    return md, s


def vr(md, name):
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def simulate(req):
    signal = np.array(
        list(zip(req["times"], req["angles"])),
        dtype=[("time", np.float64), ("road_wheel_angle", np.float64)],
    )
    md = read_model_description(req["fmu"])
    names = [v.name for v in float_outputs(md)]
    with contextlib.redirect_stdout(sys.stderr):  # FMPy prints its warnings
        r = simulate_fmu(
            req["fmu"],
            stop_time=req["stop"],
            output_interval=req["step"],
            start_values={"bar_mode": req["bar_mode"], "speed_setpoint": req["speed"]},
            input=signal,
            output=names,
            validate=True,
        )
    return {"time": r["time"].tolist(), "outputs": {n: r[n].tolist() for n in names}}


def angle_at(req, t):
    # The request's input series is on the step grid: the value at t (no interpolation).
    k = int(round(t / req["times"][1]))
    return req["angles"][min(k, len(req["angles"]) - 1)]


def state_run(req):
    md, s = slave(req["fmu"])
    outs = [v.valueReference for v in float_outputs(md)]
    s.setInt64([vr(md, "bar_mode")], [req["bar_mode"]])
    s.enterInitializationMode(startTime=0.0)
    s.setFloat64([vr(md, "speed_setpoint")], [req["speed"]])
    s.setFloat64([vr(md, "road_wheel_angle")], [angle_at(req, 0.0)])
    s.exitInitializationMode()
    rwa = vr(md, "road_wheel_angle")
    h = req["step"]
    n_save = int(round(req["save_at"] / h))
    n_end = int(round(req["stop"] / h))

    def steps(k0, k1):
        rows = []
        for k in range(k0, k1):
            t = k * h
            s.setFloat64([rwa], [angle_at(req, t)])
            s.doStep(t, h)
            rows.append(list(s.getFloat64(outs)))
        return rows

    steps(0, n_save)
    saved = s.getFMUState()
    first = steps(n_save, n_end)
    s.setFMUState(saved)
    again = steps(n_save, n_end)
    s.freeFMUState(saved)
    s.terminate()
    s.freeInstance()
    return {"first": first, "again": again}


def rss_kb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def instances(req):
    # As a tool that keeps the FMU loaded: one instance alive throughout (so that the library
    # stays mapped; FMPy unloads it with each fmi3FreeInstance otherwise), n more created, run,
    # rolled back and freed one after another, each in FMPy's own FMU3Slave.
    md = read_model_description(req["fmu"])
    unzipdir = extract(req["fmu"])

    def new(name):
        return FMU3Slave(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )

    keeper = new("keeper")
    keeper.instantiate()
    rss = []
    for k in range(req["n"]):
        s = new(f"i{k}")
        s.instantiate()
        s.enterInitializationMode(startTime=0.0)
        s.exitInitializationMode()
        for j in range(10):
            s.doStep(j * 0.01, 0.01)
        state = s.getFMUState()
        s.setFMUState(state)
        s.freeFMUState(state)
        s.terminate()
        s.freeInstance()
        del s
        gc.collect()  # FMPy's FMU3Slave holds reference cycles: count what the FMU keeps
        rss.append(rss_kb())
    keeper.freeInstance()
    return {"rss_kb": rss}


def bad_step(req):
    messages = []

    def log(env, status, category, message):
        messages.append([status, category.decode(), message.decode()])

    md, s = slave(req["fmu"], log=log)
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    raised = None
    try:
        s.doStep(0.0, req["step"])
    except FMICallException as e:
        raised = str(e)
    # The instance still works after the refusal: a whole step is taken.
    s.doStep(0.0, 0.002)
    t = s.getFloat64([0])[0]
    s.terminate()
    s.freeInstance()
    return {"raised": raised, "messages": messages, "time_after": t}


def main():
    mode = sys.argv[1]
    req = json.load(sys.stdin)
    if mode == "validate":
        out = {"problems": validate_fmu(req["fmu"])}
    elif mode == "simulate":
        out = simulate(req)
    elif mode == "state":
        out = state_run(req)
    elif mode == "instances":
        out = instances(req)
    elif mode == "bad_step":
        out = bad_step(req)
    else:
        raise SystemExit(f"unknown mode {mode}")
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
