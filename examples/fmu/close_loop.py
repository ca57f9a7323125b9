"""Closes the active-bar PID (the built-in one of src/ecu/controller.rs with hil-config/ecu.toml's
gains) around rollplant's FMU with FMPy, on paper-fig5 at 75 km/h, and plots roll with and
without it (an SVG written by hand: no plotting package needed).

    scripts/build-fmu.sh && .venv/bin/python examples/fmu/close_loop.py out/rollplant.fmu out/close_loop.svg

Without the controller the car has the passive bar (bar_mode = passive); with it, the passive bar
plus the actuator (bar_mode = active) driven every 1 ms communication step from the FMU's roll and
roll rate, as the plant's ECU does from ROLL_STATE.
"""
import math
import sys

from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave

# hil-config/ecu.toml, converted to SI (rad): per degree -> per radian.
KP = 600.0 * 180 / math.pi  # N m/rad
KI = 1000.0 * 180 / math.pi  # N m/(rad s)
KD = 50.0 * 180 / math.pi  # N m s/rad
LIMIT = 3000.0  # N m per axle
FRONT = 0.6  # front share


def fig5(t):
    """paper-fig5 (hil-config/maneuvers/paper-fig5.csv): 0 until 0.5 s, ramp to 3.81 deg at 1.08 s."""
    a = 3.81 * min(max((t - 0.5) / 0.58, 0.0), 1.0)
    return math.radians(a)


def run(fmu, controlled, stop=8.0, h=1e-3):
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(fmu),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="close_loop")
    s.instantiate()
    s.setInt64([vr["bar_mode"]], [2 if controlled else 1])
    s.enterInitializationMode(startTime=0.0)
    s.setFloat64([vr["speed_setpoint"]], [75 / 3.6])
    s.exitInitializationMode()
    outs = [vr[n] for n in ("roll", "roll_rate", "wheel_load_fl", "wheel_load_fr",
                            "wheel_load_rl", "wheel_load_rr")]
    integral, torque = 0.0, [0.0, 0.0]
    times, rolls, min_load = [0.0], [0.0], math.inf
    limit = LIMIT / max(FRONT, 1 - FRONT)
    for k in range(int(round(stop / h))):
        t = k * h
        s.setFloat64([vr["road_wheel_angle"], vr["bar_torque_cmd_front"], vr["bar_torque_cmd_rear"]],
                     [fig5(t), torque[0], torque[1]])
        s.doStep(t, h)
        roll, rate, *loads = s.getFloat64(outs)
        min_load = min(min_load, *loads)
        times.append(t + h)
        rolls.append(math.degrees(roll))
        if controlled:  # the PID of src/ecu/controller.rs: anti-windup by a frozen integral
            i = integral + roll * h
            wanted = -(KP * roll + KI * i + KD * rate)
            total = max(-limit, min(limit, wanted))
            if total == wanted:
                integral = i
            torque = [total * FRONT, total * (1 - FRONT)]
    s.terminate()
    s.freeInstance()
    return times, rolls, min_load


def svg(path, series):
    w, h, m = 720, 360, 50
    t_max = max(max(t) for _, t, _ in series)
    r_max = max(max(abs(x) for x in r) for _, _, r in series) * 1.1
    sx = lambda t: m + (w - 2 * m) * t / t_max
    sy = lambda r: h - m - (h - 2 * m) * r / r_max
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
             f'<rect width="{w}" height="{h}" fill="white"/>',
             f'<line x1="{m}" y1="{h-m}" x2="{w-m}" y2="{h-m}" stroke="black"/>',
             f'<line x1="{m}" y1="{m}" x2="{m}" y2="{h-m}" stroke="black"/>',
             f'<text x="{w/2}" y="{h-12}" text-anchor="middle">time (s)</text>',
             f'<text x="14" y="{h/2}" transform="rotate(-90 14 {h/2})" text-anchor="middle">roll (deg)</text>',
             f'<text x="{w/2}" y="24" text-anchor="middle">rollplant FMU, paper-fig5 at 75 km/h</text>']
    for k in range(0, int(t_max) + 1):
        parts.append(f'<text x="{sx(k)}" y="{h-m+16}" text-anchor="middle">{k}</text>')
    for k in range(0, int(r_max) + 1, 2):
        parts.append(f'<text x="{m-6}" y="{sy(k)+4}" text-anchor="end">{k}</text>')
    for n, (label, t, r) in enumerate(series):
        colour = ["#c0392b", "#2471a3"][n]
        pts = " ".join(f"{sx(a):.1f},{sy(b):.2f}" for a, b in zip(t[::10], r[::10]))
        parts.append(f'<polyline fill="none" stroke="{colour}" stroke-width="1.5" points="{pts}"/>')
        parts.append(f'<text x="{w-m-260}" y="{m+18*n+10}" fill="{colour}">{label}</text>')
    parts.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(parts))


def main():
    fmu = sys.argv[1] if len(sys.argv) > 1 else "out/rollplant.fmu"
    out = sys.argv[2] if len(sys.argv) > 2 else "out/close_loop.svg"
    series = []
    for controlled, label in [(False, "passive bar, no controller"), (True, "active bar, PID on roll")]:
        t, r, load = run(fmu, controlled)
        peak = max(abs(x) for x in r)
        print(f"{label}: max |roll| {peak:.2f} deg, final roll {r[-1]:.2f} deg, min wheel load {load:.1f} N")
        series.append((f"{label} (max {peak:.2f} deg)", t, r))
    svg(out, series)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
