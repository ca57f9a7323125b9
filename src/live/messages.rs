//! The JSON messages of the recording and the streams, one struct per topic, each with the JSON
//! schema derived from it (`schemars`), so the schema and the messages cannot disagree.
//!
//! Units are the bus's edge units, as in the CSV: degrees, deg/s, km/h, N, N m, m, m/s^2.

use super::{LiveSample, SampleTiming};
use crate::bus::FaultBits;
use crate::bus::supervision::RejectKind;
use crate::can::Frame;
use crate::can::dbc::Database;
use crate::model::BarMode;
use schemars::JsonSchema;
use serde::Serialize;
use std::collections::BTreeMap;

/// `/vehicle/state`: the body's motion, in edge units.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct VehicleState {
    /// Model time, s.
    pub time_s: f64,
    /// Loop tick index (in `simulate`, the step index).
    pub tick: u64,
    /// Roll angle, deg, positive with the left side up.
    pub roll_deg: f64,
    /// Roll rate, deg/s.
    pub roll_rate_dps: f64,
    /// Pitch angle, deg, positive nose up.
    pub pitch_deg: f64,
    /// Pitch rate, deg/s.
    pub pitch_rate_dps: f64,
    /// Heave of the body at the CG, m, positive up.
    pub heave_m: f64,
    /// Lateral acceleration, m/s^2, positive left.
    pub lateral_accel_mps2: f64,
    /// Longitudinal acceleration, m/s^2.
    pub longitudinal_accel_mps2: f64,
    /// Speed over ground, km/h.
    pub speed_kmh: f64,
    /// Sideslip angle, deg.
    pub sideslip_deg: f64,
    /// Yaw rate, deg/s.
    pub yaw_rate_dps: f64,
    /// Yaw angle, deg.
    pub yaw_deg: f64,
    /// Ground position X, m.
    pub x_m: f64,
    /// Ground position Y, m.
    pub y_m: f64,
    /// Distance the CG has travelled along its path, m (where the road is read).
    pub distance_m: f64,
}

/// `/vehicle/wheels`: wheel loads, load transfer and lift-off.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct VehicleWheels {
    /// Model time, s.
    pub time_s: f64,
    /// Vertical load front left, N.
    pub load_fl_n: f64,
    /// Vertical load front right, N.
    pub load_fr_n: f64,
    /// Vertical load rear left, N.
    pub load_rl_n: f64,
    /// Vertical load rear right, N.
    pub load_rr_n: f64,
    /// Load transfer ratio, front axle (+-1 at lift-off).
    pub ltr_front: f64,
    /// Load transfer ratio, rear axle.
    pub ltr_rear: f64,
    /// Front left wheel off the road.
    pub lifted_fl: bool,
    /// Front right wheel off the road.
    pub lifted_fr: bool,
    /// Rear left wheel off the road.
    pub lifted_rl: bool,
    /// Rear right wheel off the road.
    pub lifted_rr: bool,
    /// Passive bar force at the wheel, front, N.
    pub bar_force_front_n: f64,
    /// Passive bar force at the wheel, rear, N.
    pub bar_force_rear_n: f64,
    /// Road height under the front left wheel, m, up from the road's start level.
    pub road_fl_m: f64,
    /// Road height under the front right wheel, m.
    pub road_fr_m: f64,
    /// Road height under the rear left wheel, m.
    pub road_rl_m: f64,
    /// Road height under the rear right wheel, m.
    pub road_rr_m: f64,
    /// Friction under the front left wheel, a fraction of the tire data's own surface.
    pub mu_fl: f64,
    /// Friction under the front right wheel.
    pub mu_fr: f64,
    /// Friction under the rear left wheel.
    pub mu_rl: f64,
    /// Friction under the rear right wheel.
    pub mu_rr: f64,
}

/// `/vehicle/inputs`: what the model was driven with.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct VehicleInputs {
    /// Model time, s.
    pub time_s: f64,
    /// Road-wheel angle applied, deg.
    pub road_wheel_angle_deg: f64,
    /// Road-wheel angle last commanded (accepted), deg.
    pub road_wheel_angle_cmd_deg: f64,
    /// The steering command timed out (the fallback steers).
    pub steer_timed_out: bool,
    /// Bar mode: none, passive or active.
    pub bar_mode: &'static str,
    /// Bar mode code (0 none, 1 passive, 2 active).
    pub bar_mode_code: u8,
    /// Active-bar torque commanded, front, N m.
    pub bar_torque_cmd_front_nm: f64,
    /// Active-bar torque commanded, rear, N m.
    pub bar_torque_cmd_rear_nm: f64,
    /// Active-bar torque delivered, front, N m.
    pub bar_torque_front_nm: f64,
    /// Active-bar torque delivered, rear, N m.
    pub bar_torque_rear_nm: f64,
}

/// Frames rejected so far, by kind.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct Rejected {
    /// An ID the plant does not read.
    pub unknown_id: u64,
    /// Faster than three times the period.
    pub flood: u64,
    /// Wrong DLC.
    pub wrong_dlc: u64,
    /// Bad checksum.
    pub bad_checksum: u64,
    /// Counter jumped.
    pub counter_jump: u64,
    /// Counter repeated.
    pub counter_frozen: u64,
    /// A value outside its DBC range.
    pub out_of_range: u64,
    /// All of them.
    pub total: u64,
}

/// `/plant/status`: run state, faults, rejections, loop timing.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct PlantStatus {
    /// Model time, s.
    pub time_s: f64,
    /// Loop tick index.
    pub tick: u64,
    /// Run state: idle, running, paused or faulted.
    pub mode: &'static str,
    /// Run state code (0 idle, 1 running, 2 paused, 3 faulted).
    pub mode_code: u8,
    /// Faults seen so far (PLANT_STATUS's fault bits, or-ed over the run), by name.
    pub faults: Vec<&'static str>,
    /// The same as a bit word.
    pub fault_bits: u32,
    /// Frames rejected so far, by kind.
    pub rejected: Rejected,
    /// Overrun ticks so far.
    pub overruns: u64,
    /// Worst wake-up lateness since the previous sample, us.
    pub worst_lateness_us: f64,
}

/// `/can/frames`: one frame in or out, raw and decoded.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct CanFrame {
    /// rx (read by the plant) or tx (sent by the plant).
    pub direction: &'static str,
    /// The ID.
    pub id: u32,
    /// 29-bit ID.
    pub extended: bool,
    /// CAN FD frame.
    pub fd: bool,
    /// CAN FD bit-rate switch.
    pub brs: bool,
    /// Data bytes as upper-case hex, as in a candump log.
    pub data: String,
    /// The bus profile's message this frame is, if it is one.
    pub message: Option<String>,
    /// Its signals' physical values by name (empty when it is not a profile message).
    pub signals: BTreeMap<String, f64>,
}

/// One topic: its name, the schema's name and the JSON schema text.
pub struct Topic {
    /// The topic.
    pub topic: &'static str,
    /// The schema's name.
    pub schema_name: &'static str,
    /// The JSON schema.
    pub schema: Vec<u8>,
}

/// The seven topics, in the order of [`TopicId`].
pub fn topics() -> Vec<Topic> {
    fn t<T: JsonSchema>(topic: &'static str, schema_name: &'static str) -> Topic {
        // Inlined (no `$ref`s): viewers read the field types straight from the schema.
        let schema = schemars::generate::SchemaSettings::default()
            .with(|s| s.inline_subschemas = true)
            .into_generator()
            .into_root_schema_for::<T>();
        Topic {
            topic,
            schema_name,
            schema: serde_json::to_vec(&schema).expect("a schema serialises"),
        }
    }
    vec![
        t::<VehicleState>("/vehicle/state", "rollplant.VehicleState"),
        t::<VehicleWheels>("/vehicle/wheels", "rollplant.VehicleWheels"),
        t::<VehicleInputs>("/vehicle/inputs", "rollplant.VehicleInputs"),
        t::<PlantStatus>("/plant/status", "rollplant.PlantStatus"),
        t::<CanFrame>("/can/frames", "rollplant.CanFrame"),
        t::<super::scene::SceneUpdate>("/vehicle/scene", "foxglove.SceneUpdate"),
        t::<super::scene::FrameTransform>("/tf", "foxglove.FrameTransform"),
    ]
}

/// Index of a topic in [`topics`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopicId {
    /// `/vehicle/state`.
    State = 0,
    /// `/vehicle/wheels`.
    Wheels = 1,
    /// `/vehicle/inputs`.
    Inputs = 2,
    /// `/plant/status`.
    Status = 3,
    /// `/can/frames`.
    Frames = 4,
    /// `/vehicle/scene`.
    Scene = 5,
    /// `/tf`.
    Tf = 6,
}

/// The number of topics.
pub const TOPIC_COUNT: usize = 7;

/// The four per-sample messages of a sample.
pub struct SampleMessages {
    /// `/vehicle/state`.
    pub state: VehicleState,
    /// `/vehicle/wheels`.
    pub wheels: VehicleWheels,
    /// `/vehicle/inputs`.
    pub inputs: VehicleInputs,
    /// `/plant/status`.
    pub status: PlantStatus,
}

fn bar_mode_name(m: BarMode) -> (&'static str, u8) {
    match m {
        BarMode::None => ("none", 0),
        BarMode::Passive => ("passive", 1),
        BarMode::Active => ("active", 2),
    }
}

fn mode_name(code: u8) -> &'static str {
    match code {
        0 => "idle",
        1 => "running",
        2 => "paused",
        3 => "faulted",
        _ => "unknown",
    }
}

fn fault_names(bits: FaultBits) -> Vec<&'static str> {
    FaultBits::NAMED
        .iter()
        .filter(|(b, _)| bits.contains(*b))
        .map(|&(_, n)| n)
        .collect()
}

impl SampleMessages {
    /// The messages of one sample, with the status accumulated since the previous one.
    pub fn of(s: &LiveSample, status: &SampleTiming) -> Self {
        let o = &s.out;
        let (bar_mode, bar_mode_code) = bar_mode_name(s.inputs.bar_mode);
        let lifted = o.wheel_lifted();
        let r = &s.rejected;
        let k = |kind: RejectKind| {
            RejectKind::ALL
                .iter()
                .position(|&x| x == kind)
                .map_or(0, |i| r[i])
        };
        Self {
            state: VehicleState {
                time_s: s.time_s,
                tick: s.tick,
                roll_deg: o.roll.to_degrees(),
                roll_rate_dps: o.roll_rate.to_degrees(),
                pitch_deg: o.pitch.to_degrees(),
                pitch_rate_dps: o.pitch_rate.to_degrees(),
                heave_m: o.heave,
                lateral_accel_mps2: o.lateral_accel,
                longitudinal_accel_mps2: o.longitudinal_accel,
                speed_kmh: o.speed * 3.6,
                sideslip_deg: o.sideslip.to_degrees(),
                yaw_rate_dps: o.yaw_rate.to_degrees(),
                yaw_deg: o.yaw.to_degrees(),
                x_m: o.x,
                y_m: o.y,
                distance_m: o.distance,
            },
            wheels: VehicleWheels {
                time_s: s.time_s,
                load_fl_n: o.wheel_load[0],
                load_fr_n: o.wheel_load[1],
                load_rl_n: o.wheel_load[2],
                load_rr_n: o.wheel_load[3],
                ltr_front: o.load_transfer_ratio[0],
                ltr_rear: o.load_transfer_ratio[1],
                lifted_fl: lifted[0],
                lifted_fr: lifted[1],
                lifted_rl: lifted[2],
                lifted_rr: lifted[3],
                bar_force_front_n: o.bar_force[0],
                bar_force_rear_n: o.bar_force[1],
                road_fl_m: o.road_height[0],
                road_fr_m: o.road_height[1],
                road_rl_m: o.road_height[2],
                road_rr_m: o.road_height[3],
                mu_fl: o.road_mu[0],
                mu_fr: o.road_mu[1],
                mu_rl: o.road_mu[2],
                mu_rr: o.road_mu[3],
            },
            inputs: VehicleInputs {
                time_s: s.time_s,
                road_wheel_angle_deg: o.road_wheel_angle.to_degrees(),
                road_wheel_angle_cmd_deg: s.steer_command.to_degrees(),
                steer_timed_out: s.steer_timed_out,
                bar_mode,
                bar_mode_code,
                bar_torque_cmd_front_nm: s.inputs.bar_torque_cmd[0],
                bar_torque_cmd_rear_nm: s.inputs.bar_torque_cmd[1],
                bar_torque_front_nm: o.bar_torque[0],
                bar_torque_rear_nm: o.bar_torque[1],
            },
            status: PlantStatus {
                time_s: s.time_s,
                tick: s.tick,
                mode: mode_name(s.mode),
                mode_code: s.mode,
                faults: fault_names(s.faults),
                fault_bits: s.faults.bits(),
                rejected: Rejected {
                    unknown_id: k(RejectKind::UnknownId),
                    flood: k(RejectKind::Flood),
                    wrong_dlc: k(RejectKind::WrongDlc),
                    bad_checksum: k(RejectKind::BadChecksum),
                    counter_jump: k(RejectKind::CounterJump),
                    counter_frozen: k(RejectKind::CounterFrozen),
                    out_of_range: k(RejectKind::OutOfRange),
                    total: r.iter().sum(),
                },
                overruns: status.overruns,
                worst_lateness_us: status.worst_lateness_ns as f64 * 1e-3,
            },
        }
    }
}

/// Decodes frames by a bus profile's messages.
pub struct FrameDecoder {
    database: Database,
    /// IDs of the profile's input and output messages.
    ids: Vec<crate::can::CanId>,
}

impl FrameDecoder {
    /// A decoder for `profile`'s messages.
    pub fn new(profile: &crate::bus::BusProfile) -> Self {
        let ids = profile
            .inputs()
            .iter()
            .chain(profile.outputs())
            .map(|m| m.id())
            .collect();
        Self {
            database: profile.database().clone(),
            ids,
        }
    }

    /// The `/can/frames` message of `frame`.
    pub fn message(&self, frame: &Frame, received: bool) -> CanFrame {
        let mut data = String::with_capacity(frame.len() * 2);
        for b in frame.data() {
            data.push_str(&format!("{b:02X}"));
        }
        let def = self
            .ids
            .contains(&frame.can_id())
            .then(|| self.database.message_by_id(frame.can_id()))
            .flatten();
        let signals = def
            .map(|m| {
                m.signals()
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| m.is_present(*k, frame.data()))
                    .map(|(_, s)| (s.name().to_owned(), s.layout().get(frame.data())))
                    .collect()
            })
            .unwrap_or_default();
        CanFrame {
            direction: if received { "rx" } else { "tx" },
            id: frame.id(),
            extended: frame.is_extended(),
            fd: frame.is_fd(),
            brs: frame.bitrate_switch(),
            data,
            message: def.map(|m| m.name().to_owned()),
            signals,
        }
    }
}
