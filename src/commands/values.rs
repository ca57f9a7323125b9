//! The command line's spelling of the choices the rooms below define: each value's name and its
//! line in `--help`, so that only the commands' room knows clap.

use crate::campaign::BuiltinEcu;
use crate::can::transport::Interface;
use crate::ecu::Controller;
use crate::model::BarMode;

/// `impl clap::ValueEnum` for a choice: each variant, its name and its help line.
macro_rules! value_enum {
    ($ty:ty { $($variant:path => $name:literal: $help:literal,)* }) => {
        impl clap::ValueEnum for $ty {
            fn value_variants<'a>() -> &'a [Self] {
                &[$($variant),*]
            }

            fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
                Some(match self {
                    $($variant => clap::builder::PossibleValue::new($name).help($help),)*
                })
            }
        }
    };
}

value_enum!(Interface {
    Interface::Socketcan => "socketcan": "The kernel's SocketCAN (`can0`, `vcan0`, ...)",
    Interface::UdpMulticast => "udp_multicast":
        "python-can's `udp_multicast` wire format: one msgpack datagram per frame",
    Interface::Virtual => "virtual":
        "An in-process bus: endpoints on the same channel name hear each other",
});

/// The command line's `--bar` choices, each with its `--help` line. [`BarMode`] lives in the
/// model crate, where `impl clap::ValueEnum` cannot be written (and the model knows no clap): a
/// value parser instead, used as `#[arg(value_parser = bar_mode())]`.
const BAR_MODES: [(BarMode, &str, &str); 3] = [
    (BarMode::None, "none", "No stabilizer bar"),
    (BarMode::Passive, "passive", "The passive bar of eq. (3)"),
    (
        BarMode::Active,
        "active",
        "The passive bar plus the active actuator's commanded torque (a rotary actuator between \
         the bar halves: locked it is the passive bar, driven it adds torque)",
    ),
];

/// The value parser of `--bar`: the names of [`BAR_MODES`], shown with their help lines.
pub fn bar_mode() -> impl clap::builder::TypedValueParser<Value = BarMode> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    PossibleValuesParser::new(BAR_MODES.map(|(_, name, help)| PossibleValue::new(name).help(help)))
        .map(|name: String| {
            BAR_MODES
                .iter()
                .find(|(_, n, _)| *n == name)
                .map(|(b, _, _)| *b)
                .expect("PossibleValuesParser passes only the names it lists")
        })
}

value_enum!(Controller {
    Controller::None => "none":
        "Steering only; with the active bar, ABAR_CMD carries zero torque (the actuator locked)",
    Controller::Pid => "pid": "The active-bar PID of `hil-config/ecu.toml`",
});

value_enum!(BuiltinEcu {
    BuiltinEcu::BuiltinPid => "builtin-pid":
        "The active-bar PID of `hil-config/ecu.toml`, with its fail-safe: zero torque when \
         ROLL_STATE has been silent for 20 ms",
    BuiltinEcu::WeakPid => "weak-pid":
        "The same PID without the fail-safe: it keeps controlling on the last roll it read (a \
         weak ECU, to show that a suite catches it)",
    BuiltinEcu::Silent => "silent": "An ECU that sends nothing (no ABAR_CMD at all)",
});

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    /// Each choice's command-line name is the one its own room prints and parses.
    #[test]
    fn names_match_the_rooms_own_spelling() {
        for i in Interface::value_variants() {
            let name = i.to_possible_value().unwrap().get_name().to_owned();
            assert_eq!(name, i.name());
            assert_eq!(name.parse::<Interface>().unwrap(), *i);
        }
        for (b, name, _) in BAR_MODES {
            assert_eq!(serde_json::to_value(b).unwrap(), name);
        }
        for c in Controller::value_variants() {
            let name = c.to_possible_value().unwrap().get_name().to_owned();
            assert_eq!(serde_json::to_value(c).unwrap(), name);
        }
        for e in BuiltinEcu::value_variants() {
            let name = e.to_possible_value().unwrap().get_name().to_owned();
            assert_eq!(serde_json::to_value(e).unwrap(), name);
        }
    }
}
