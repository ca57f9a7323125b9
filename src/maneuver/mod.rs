//! Steering rules as data: road-wheel angle breakpoints against time.
//!
//! A rule is a CSV file with the header `time_s,road_wheel_angle_deg`, interpolated linearly
//! and held after its last row (and before its first). Lines starting with `#` are comments;
//! `# key: value` comments carry metadata (`label`, `duration_s`, `speed_kmh`). The named rules
//! ship in `hil-config/maneuvers/`.

mod rule;

pub use rule::{ManeuverError, NAMED_RULES, SteeringRule, named};
