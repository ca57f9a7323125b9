"""A steering rule CSV (`time_s,road_wheel_angle_deg`, `#` comments) as rollplant reads it:
interpolated linearly, held before the first and after the last row. Shared by the python ECUs."""


def load_rule(path):
    times, angles = [], []
    for line in open(path):
        line = line.strip()
        if not line or line.startswith("#") or line.startswith("time_s"):
            continue
        t, a = line.split(",")
        times.append(float(t))
        angles.append(float(a))

    def angle_at(t):
        if t <= times[0]:
            return angles[0]
        for k in range(1, len(times)):
            if t < times[k]:
                t0, t1, a0, a1 = times[k - 1], times[k], angles[k - 1], angles[k]
                return a0 + (a1 - a0) * (t - t0) / (t1 - t0)
        return angles[-1]

    return angle_at
