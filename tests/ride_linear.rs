//! Out of sample: the linear model's ride (`analysis::ride`, the road r_ij as an input of the
//! linearised model) against the nonlinear model in the time domain on the same road, its
//! wheel hop against the closed form of a wheel on its spring, damper and tire, and its body
//! bounce against the closed form of the half car (heave, pitch and the two axles' wheels).

use nalgebra::{Complex, Matrix4, Vector4};
use rollplant::analysis::ride::{RideModel, RideOutput, peak_hz};
use rollplant::config::load_road;
use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::sim::weighting::Weighting;
use rollplant::sim::{Ride, SimSettings, simulate};

/// On the shipped class C road at 20 m/s, the Wk-weighted RMS body acceleration and the
/// We-weighted RMS roll acceleration `simulate` measures over 1.7 km are within 5 % of what the
/// linear model expects from the road's PSD, with and without the bar.
#[test]
fn on_a_class_c_road_the_time_domain_ride_is_the_linear_model_s() {
    let road = load_road("hil-config/roads/iso-c.toml").unwrap();
    let iso = road
        .sections
        .iter()
        .find_map(|b| b.iso8608.clone())
        .expect("an ISO 8608 section");
    let start_m = road
        .sections
        .iter()
        .find(|b| b.iso8608.is_some())
        .unwrap()
        .span_m
        .0;
    let paper = Vehicle::new(VehicleParams::paper());
    let on_road = paper.clone().with_road(road.table.clone());
    let speed = 20.0;
    let rule = SteeringRule::load("straight").unwrap();
    for bar in [BarMode::None, BarMode::Passive] {
        let settings = SimSettings {
            speed,
            bar_mode: bar,
            hold_speed: true,
            dt: 1e-3,
            duration: 90.0,
        };
        let (samples, _) = simulate(&on_road, &rule, &settings).unwrap();
        // From 2 s after the section's 5 m fade-in: the rear wheels are on it, the start-up
        // transient has died away.
        let from = (((start_m + 5.0) / speed + 2.0) / settings.dt) as usize;
        let ride = Ride::of(&samples[from..], paper.static_loads()).unwrap();
        let model = RideModel::of(&paper, speed, bar);
        let wk = model.expected_rms(RideOutput::HeaveAccel, &iso, Some(Weighting::Wk), 4000);
        let we = model.expected_rms(RideOutput::RollAccel, &iso, Some(Weighting::We), 4000);
        println!(
            "{bar:?}: Wk RMS {:.4} m/s^2 in the time domain, {wk:.4} expected; We roll RMS \
             {:.5} rad/s^2, {we:.5} expected",
            ride.rms_accel_wk_mps2, ride.rms_roll_accel_we
        );
        assert!(
            (ride.rms_accel_wk_mps2 / wk - 1.0).abs() <= 0.05,
            "{bar:?}: Wk {} against {wk}",
            ride.rms_accel_wk_mps2
        );
        assert!(
            (ride.rms_roll_accel_we / we - 1.0).abs() <= 0.05,
            "{bar:?}: We {} against {we}",
            ride.rms_roll_accel_we
        );
    }
}

/// Without a bar, a wheel's load per m of road under it peaks where a wheel of mass m_u on
/// its spring K and damper C (to a body that stands still at wheel-hop frequencies) and its
/// tire KT says: |F/R| = KT |m_u w^2 - K - j w C| / |KT + K - m_u w^2 + j w C|, within 2 %.
#[test]
fn the_wheel_hop_peak_is_the_closed_form_s() {
    let paper = Vehicle::new(VehicleParams::paper());
    let model = RideModel::of(&paper, 20.0, BarMode::None);
    for (axle, wheel) in [(0, 0), (1, 2)] {
        let a = paper.params().axle(axle);
        let (m, k, c, kt) = (
            a.unsprung_mass_kg,
            a.spring_npm,
            a.damper_nspm,
            a.tire_vertical_npm,
        );
        let closed = |f: f64| {
            let w = 2.0 * std::f64::consts::PI * f;
            let num = Complex::new(m * w * w - k, -w * c);
            let den = Complex::new(kt + k - m * w * w, w * c);
            kt * num.norm() / den.norm()
        };
        let linear = |f: f64| {
            model
                .response(&[RideOutput::WheelLoad(wheel)], f)
                .map_or(0.0, |h| h[0][wheel].norm())
        };
        let (fc, fl) = (
            peak_hz(closed, 4.0, 25.0, 2000),
            peak_hz(linear, 4.0, 25.0, 2000),
        );
        println!("axle {axle}: wheel-load peak {fl:.3} Hz, closed form {fc:.3} Hz");
        assert!(
            (fl / fc - 1.0).abs() <= 0.02,
            "axle {axle}: {fl} against {fc}"
        );
    }
}

/// Four wheels moved in phase by 1 m (a four-poster rig, no wheelbase delay) leave roll and the
/// bar out: the body's vertical acceleration at the CG per m of road is the half car's, whose
/// four degrees of freedom (heave z, pitch theta about the pitch axis, each axle's two wheels
/// as one) solve (K - w^2 M + j w C) X = F by hand here, from the parameters alone: the body
/// point at axle i (x_i = +l1, -l2 from the CG) moves by z + x_i theta, its suspension (2 K_i,
/// 2 C_i) acts between that point and the wheels (2 m_u), the tires (2 KT_i) between the
/// wheels and the road. Its peak is where `analyze` puts the body bounce, within 2 %.
#[test]
fn the_body_bounce_peak_is_the_half_car_s() {
    let paper = Vehicle::new(VehicleParams::paper());
    let p = paper.params();
    for bar in [BarMode::None, BarMode::Passive] {
        let model = RideModel::of(&paper, 20.0, bar);
        let b = &p.body;
        let x = [b.cg_to_front_axle_m, -b.cg_to_rear_axle_m];
        let pitch_inertia = b.pitch_inertia_kgm2 + b.sprung_mass_kg * b.cg_to_pitch_axis_m.powi(2);
        let closed = |f: f64| {
            let w = 2.0 * std::f64::consts::PI * f;
            let mut dyn_k = Matrix4::<Complex<f64>>::zeros();
            let mut force = Vector4::<Complex<f64>>::zeros();
            dyn_k[(0, 0)] -= Complex::from(w * w * b.sprung_mass_kg);
            dyn_k[(1, 1)] -= Complex::from(w * w * pitch_inertia);
            for (i, xi) in x.into_iter().enumerate() {
                let a = p.axle(i);
                let s = Complex::new(2.0 * a.spring_npm, w * 2.0 * a.damper_nspm);
                let kt = 2.0 * a.tire_vertical_npm;
                // The suspension's deflection z + x_i theta - z_u, as a row over (z, theta, z_u).
                let (dofs, gains) = ([0, 1, 2 + i], [1.0, xi, -1.0]);
                for (r, gr) in dofs.iter().zip(gains) {
                    for (c, gc) in dofs.iter().zip(gains) {
                        dyn_k[(*r, *c)] += s * (gr * gc);
                    }
                }
                dyn_k[(2 + i, 2 + i)] += Complex::from(kt - w * w * 2.0 * a.unsprung_mass_kg);
                force[2 + i] = Complex::from(kt);
            }
            let z = dyn_k
                .lu()
                .solve(&force)
                .expect("regular away from resonance")[0];
            (z * w * w).norm()
        };
        let linear = |f: f64| {
            model
                .response(&[RideOutput::HeaveAccel], f)
                .map_or(0.0, |h| h[0].iter().sum::<Complex<f64>>().norm())
        };
        let (fc, fl) = (
            peak_hz(closed, 0.5, 4.0, 2000),
            peak_hz(linear, 0.5, 4.0, 2000),
        );
        let (hc, hl) = (closed(fc), linear(fl));
        println!(
            "{bar:?}: body bounce peak {fl:.3} Hz ({hl:.2} m/s^2 per m), half car {fc:.3} Hz ({hc:.2})"
        );
        assert!((fl / fc - 1.0).abs() <= 0.02, "{bar:?}: {fl} against {fc}");
        assert!(
            (hl / hc - 1.0).abs() <= 0.02,
            "{bar:?}: peak gain {hl} against {hc}"
        );
    }
}

/// The curves `analyze --plot` draws in `ride-bode` are the table's: the heave curve peaks at
/// the body bounce and the wheel-load curve at the front wheel hop the table gives (within the
/// curve's log spacing of 1.9 %), with the bar and without.
#[test]
fn the_bode_curves_peak_where_the_ride_table_says() {
    use rollplant::analysis::{BODE_HZ, BODE_POINTS, analyze};
    let paper = Vehicle::new(VehicleParams::paper());
    let a = analyze("paper", &paper, 75.0, BarMode::Passive, 1e-3).unwrap();
    let spacing = (BODE_HZ.1 / BODE_HZ.0).ln() / (BODE_POINTS - 1) as f64;
    for r in &a.ride {
        let peak = |line: &[(f64, f64)], from: f64, to: f64| {
            line.iter()
                .filter(|(f, _)| (from..=to).contains(f))
                .fold(
                    (0.0, 0.0),
                    |best, &(f, h)| if h > best.1 { (f, h) } else { best },
                )
                .0
        };
        let heave = peak(&r.bode[0], 0.5, 4.0);
        let hop = peak(&r.bode[3], 4.0, 25.0);
        println!(
            "{:?}: Bode heave peak {heave:.3} Hz (table {:.3}), wheel load {hop:.2} Hz (table {:.2})",
            r.bar, r.heave_peak_hz, r.wheel_hop_peak_hz[0]
        );
        assert!(
            (heave / r.heave_peak_hz).ln().abs() <= spacing,
            "{:?}",
            r.bar
        );
        assert!(
            (hop / r.wheel_hop_peak_hz[0]).ln().abs() <= spacing,
            "{:?}",
            r.bar
        );
    }
}
