//! The time series of a run as CSV, in edge units (deg, km/h, N).

use crate::sim::Sample;
use std::io::Write;

/// The CSV header: one column per output.
const HEADER: &str = "time_s,road_wheel_angle_deg,roll_deg,roll_rate_dps,pitch_deg,lateral_accel_mps2,\
speed_kmh,sideslip_deg,yaw_rate_dps,x_m,y_m,load_fl_n,load_fr_n,load_rl_n,load_rr_n,\
ltr_front,ltr_rear,bar_force_front_n,bar_force_rear_n,bar_torque_front_nm,bar_torque_rear_nm";

/// Writes the header and one row per sample.
pub fn write_csv(w: &mut impl Write, samples: &[Sample]) -> std::io::Result<()> {
    writeln!(w, "{HEADER}")?;
    for s in samples {
        write_csv_row(w, s)?;
    }
    Ok(())
}

/// The CSV header line (without the newline).
pub fn csv_header() -> &'static str {
    HEADER
}

/// Writes one sample as a CSV row.
pub fn write_csv_row(w: &mut impl Write, s: &Sample) -> std::io::Result<()> {
    let o = &s.out;
    let l = o.wheel_load;
    writeln!(
        w,
        "{:.4},{:.5},{:.5},{:.5},{:.5},{:.5},{:.4},{:.5},{:.5},{:.4},{:.4},{:.2},{:.2},{:.2},{:.2},{:.5},{:.5},{:.2},{:.2},{:.2},{:.2}",
        s.time,
        o.road_wheel_angle.to_degrees(),
        o.roll.to_degrees(),
        o.roll_rate.to_degrees(),
        o.pitch.to_degrees(),
        o.lateral_accel,
        o.speed * 3.6,
        o.sideslip.to_degrees(),
        o.yaw_rate.to_degrees(),
        o.x,
        o.y,
        l[0],
        l[1],
        l[2],
        l[3],
        o.load_transfer_ratio[0],
        o.load_transfer_ratio[1],
        o.bar_force[0],
        o.bar_force[1],
        o.bar_torque[0],
        o.bar_torque[1],
    )
}
