//! The ECU's own messages: every message of the DBC that the ECU under test sends, supervised by
//! the plant whether or not it reads a signal of it (`[ecu]` of a bus profile).
//!
//! ```toml
//! [ecu]
//! node = "PSCM"                  # every message the DBC says this node transmits
//! messages = ["EPAS_INFO"]       # and/or these, by name
//! exclude = ["TesterPhysicalResPSCM"]
//! timeout_periods = 5            # default timeout: this many periods (default 5, at least 2)
//! [ecu.message."EPAS_INFO"]
//! timeout_s = 0.1                # instead of timeout_periods x its period (at least 2 periods)
//! ```
//!
//! A message's period is the profile's `[messages."NAME"] period_s`, else its
//! `GenMsgCycleTime`; a cyclic message (or one with a period and no send type) times out after
//! its timeout without a valid frame, counting from the ECU's first frame (any message of the
//! ECU's: the ECU is alive, and from then on every one of its messages must come). One sent on
//! event only, or with no period, has no timeout unless the profile gives one. Its counter and
//! checksum are checked when the profile has an `[e2e]` entry for it. The ECU's messages the
//! plant maps (its commands) are supervised as commands ([`super::supervision`]) and are not
//! among these; one the plant publishes or the restbus sends is refused.
//!
//! [`EcuMessages::schedule`] is the same messages as a restbus would send them (the DBC's send
//! types, the periods above, start values, counters and checksums): what an ECU that plays the
//! node sends besides its commands (`rollplant test`'s built-in ECU, the tests).

use std::collections::BTreeMap;
use std::time::Duration;

use serde::Deserialize;

use super::message_map::MessageMap;
use super::restbus::Schedule;
use crate::can::SendKind;
use crate::can::dbc::{Database, MessageDef};

/// `[ecu]` of a bus profile.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EcuSpec {
    /// The ECU's node in the DBC: every message it transmits.
    pub node: Option<String>,
    /// These messages, by name (besides the node's).
    #[serde(default)]
    pub messages: Vec<String>,
    /// Not these messages.
    #[serde(default)]
    pub exclude: Vec<String>,
    /// A message's timeout when the profile gives none: this many of its periods (default
    /// [`DEFAULT_TIMEOUT_PERIODS`], 2 to 1000).
    pub timeout_periods: Option<f64>,
    /// Per message, by name.
    #[serde(default)]
    pub message: BTreeMap<String, EcuMessageOverride>,
}

/// `[ecu.message."NAME"]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EcuMessageOverride {
    /// No valid frame for this long, s: the message is missing (at least two periods).
    pub timeout_s: Option<f64>,
}

/// The default timeout of an ECU message, in its periods: the shipped profiles' 50 ms for a
/// 10 ms message.
pub const DEFAULT_TIMEOUT_PERIODS: f64 = 5.0;

/// One message of the ECU's the plant supervises.
#[derive(Debug, Clone, PartialEq)]
pub struct Watched {
    /// Its codec (no quantity mapped): identifier, length, format, period, counter and checksum.
    pub map: MessageMap,
    /// No valid frame for this long: missing (`None`: sent on event, never missing).
    pub timeout: Option<Duration>,
}

/// The ECU's messages the plant supervises (`[ecu]`); empty without the table.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EcuMessages {
    /// The ECU's node, if `[ecu] node` names it.
    pub node: Option<String>,
    /// The messages, in DBC order.
    pub messages: Vec<Watched>,
    /// The same messages as a sender plays them (see the module doc).
    pub schedule: Schedule,
}

impl EcuMessages {
    /// Whether `[ecu]` supervises anything.
    pub fn is_empty(&self) -> bool {
        self.messages.is_empty()
    }
}

/// A `[ecu]` that cannot be used: the key under `[ecu]` and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("ecu.{key}: {reason}")]
pub struct EcuError {
    /// The key under `[ecu]`.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

fn err(key: &str, reason: impl Into<String>) -> EcuError {
    EcuError {
        key: key.to_owned(),
        reason: reason.into(),
    }
}

/// The indices into `db.messages()` that `spec` supervises, in DBC order: the node's and the
/// listed messages, less `exclude` and less the messages the plant reads (`inputs`, supervised
/// as commands). A message the plant publishes (`outputs`) or the restbus sends (`restbus`) is
/// refused: the ECU cannot send it too.
pub(crate) fn select(
    db: &Database,
    spec: &EcuSpec,
    inputs: &[&str],
    outputs: &[&str],
    restbus: &[&str],
) -> Result<Vec<usize>, EcuError> {
    if let Some(n) = spec
        .node
        .as_deref()
        .filter(|n| !db.nodes().iter().any(|k| k == n))
    {
        return Err(err(
            "node",
            format!(
                "the DBC has no node \"{n}\" (its nodes: {})",
                db.nodes().join(", ")
            ),
        ));
    }
    let known = |n: &str| db.messages().iter().any(|m| m.name() == n);
    for (key, names) in [("messages", &spec.messages), ("exclude", &spec.exclude)] {
        if let Some(n) = names.iter().find(|n| !known(n)) {
            return Err(err(key, format!("the DBC has no message \"{n}\"")));
        }
    }
    if spec.node.is_none() && spec.messages.is_empty() {
        return Err(err(
            "node",
            "names nothing: give the ECU's `node` or its `messages`",
        ));
    }
    let mut chosen = Vec::new();
    for (k, m) in db.messages().iter().enumerate() {
        let listed = spec.messages.iter().any(|n| n == m.name());
        let of_node = spec.node.is_some() && m.transmitter() == spec.node.as_deref();
        if !(listed || of_node) || spec.exclude.iter().any(|e| e == m.name()) {
            continue;
        }
        if inputs.contains(&m.name()) {
            continue;
        }
        let key = if listed { "messages" } else { "node" };
        if outputs.contains(&m.name()) {
            return Err(err(
                key,
                format!(
                    "{} is published by the plant (an output maps it): the ECU cannot send it \
                     too; `exclude` it",
                    m.name()
                ),
            ));
        }
        if restbus.contains(&m.name()) {
            return Err(err(
                key,
                format!(
                    "{} is sent by the restbus: the ECU cannot send it too; `exclude` it here \
                     or in [restbus]",
                    m.name()
                ),
            ));
        }
        chosen.push(k);
    }
    for name in spec.message.keys() {
        let Some(m) = db.messages().iter().position(|m| m.name() == name) else {
            return Err(err(
                &format!("message.\"{name}\""),
                "the DBC has no such message",
            ));
        };
        if !chosen.contains(&m) {
            return Err(err(
                &format!("message.\"{name}\""),
                "is not one of the ECU's supervised messages (node, messages, exclude)",
            ));
        }
    }
    Ok(chosen)
}

/// The timeout of message `m` with period `period` (`None`: none known): the profile's
/// `timeout_s`, else `timeout_periods` of its period for a message sent cyclically; none for a
/// message sent on event only or with no period. A timeout shorter than two periods is refused,
/// as an input's is.
pub(crate) fn timeout(
    spec: &EcuSpec,
    m: &MessageDef,
    period: Option<Duration>,
) -> Result<Option<Duration>, EcuError> {
    let periods = match spec.timeout_periods {
        None => DEFAULT_TIMEOUT_PERIODS,
        Some(n) if n.is_finite() && (2.0..=1000.0).contains(&n) => n,
        Some(n) => {
            return Err(err("timeout_periods", format!("{n} is outside [2, 1000]")));
        }
    };
    let key = format!("message.\"{}\".timeout_s", m.name());
    match spec.message.get(m.name()).and_then(|o| o.timeout_s) {
        Some(t) if !(t.is_finite() && (1e-3..=60.0).contains(&t)) => {
            Err(err(&key, format!("{t} s is outside [0.001, 60] s")))
        }
        Some(t) => {
            if let Some(p) = period.filter(|p| t < 2.0 * p.as_secs_f64()) {
                return Err(err(
                    &key,
                    format!(
                        "{t} s is shorter than two periods of {} ({} s)",
                        m.name(),
                        p.as_secs_f64()
                    ),
                ));
            }
            Ok(Some(Duration::from_secs_f64(t)))
        }
        None => {
            let cyclic = match m.send().kind {
                Some(k) => matches!(k, SendKind::Cyclic | SendKind::CyclicAndOnEvent),
                None => true,
            };
            Ok(period
                .filter(|_| cyclic)
                .map(|p| p.mul_f64(periods).min(Duration::from_secs(60))))
        }
    }
}
