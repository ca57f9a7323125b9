//! Loads a DBC file into message and signal layouts, checked for what the codec supports.
//!
//! `dbc/rollplant.dbc` is embedded in the binary ([`EMBEDDED_DBC`]) and parsed once at start-up
//! with the `can-dbc` crate. Parsing at run time rather than generating code at build time keeps
//! the DBC the single source of truth with no generated code to review or keep in step, gives a
//! clear error naming the message and signal when the file and the code disagree, and lets a bench
//! load a copy of the file that differs only in scaling or layout. The cost is paid once at
//! start-up (measured here: about 0.7 ms in a release build, 8 ms in a debug build); after that
//! the codec works on copied [`SignalLayout`]s and never looks at this module again.

use std::time::Duration;

use can_dbc::{AttributeValue, ByteOrder, MessageId, MultiplexIndicator, NumericValue, ValueType};

use super::frame::MAX_STANDARD_ID;
use super::signal::SignalLayout;

/// The project's DBC, `dbc/rollplant.dbc`, as compiled into the binary.
pub const EMBEDDED_DBC: &str = include_str!("../../dbc/rollplant.dbc");

/// Name of the message attribute that holds a message's period in milliseconds.
pub const CYCLE_TIME_ATTRIBUTE: &str = "GenMsgCycleTime";

/// Why a DBC could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DbcError {
    /// The text is not valid DBC.
    #[error("DBC does not parse: {0}")]
    Parse(String),
    /// A message or signal uses a feature the codec does not implement.
    #[error(
        "DBC message {message}{}: {what} is not supported",
        signal_suffix(signal)
    )]
    Unsupported {
        /// Message name.
        message: String,
        /// Signal name, empty when the message itself is the problem.
        signal: String,
        /// What is not supported.
        what: String,
    },
    /// Two messages share an identifier.
    #[error("DBC messages {first} and {second} share the identifier 0x{id:03X}")]
    DuplicateId {
        /// The identifier.
        id: u16,
        /// The first message with it.
        first: String,
        /// The second message with it.
        second: String,
    },
    /// A message the plant needs is missing.
    #[error("DBC has no message {0}")]
    MissingMessage(String),
    /// A signal the plant needs is missing.
    #[error("DBC message {message} has no signal {signal}")]
    MissingSignal {
        /// Message name.
        message: String,
        /// Signal name.
        signal: String,
    },
    /// A message or signal exists but not in the shape the plant relies on.
    #[error("DBC message {message}: {what}")]
    WrongShape {
        /// Message name.
        message: String,
        /// What is wrong.
        what: String,
    },
}

fn signal_suffix(signal: &str) -> String {
    if signal.is_empty() {
        String::new()
    } else {
        format!(" signal {signal}")
    }
}

/// A signal as the DBC defines it.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalDef {
    name: String,
    unit: String,
    layout: SignalLayout,
    values: Vec<(i64, String)>,
}

impl SignalDef {
    /// The signal's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The unit string of the physical value (DBC units: deg, km/h, N m, ...).
    pub fn unit(&self) -> &str {
        &self.unit
    }

    /// Where the signal sits and how it scales.
    pub fn layout(&self) -> SignalLayout {
        self.layout
    }

    /// The `VAL_` table: raw value and its name, in DBC order (empty if none).
    pub fn value_names(&self) -> &[(i64, String)] {
        &self.values
    }
}

/// A message as the DBC defines it.
#[derive(Debug, Clone, PartialEq)]
pub struct MessageDef {
    name: String,
    id: u16,
    dlc: u8,
    cycle_time: Option<Duration>,
    signals: Vec<SignalDef>,
}

impl MessageDef {
    /// The message's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The 11-bit identifier.
    pub fn id(&self) -> u16 {
        self.id
    }

    /// The number of data bytes.
    pub fn dlc(&self) -> u8 {
        self.dlc
    }

    /// The `GenMsgCycleTime` period; `None` when the attribute is absent or 0.
    pub fn cycle_time(&self) -> Option<Duration> {
        self.cycle_time
    }

    /// The signals in DBC order.
    pub fn signals(&self) -> &[SignalDef] {
        &self.signals
    }

    /// Looks a signal up by name.
    pub fn signal(&self, name: &str) -> Result<&SignalDef, DbcError> {
        self.signals
            .iter()
            .find(|s| s.name == name)
            .ok_or_else(|| DbcError::MissingSignal {
                message: self.name.clone(),
                signal: name.to_owned(),
            })
    }
}

/// All messages of a DBC, checked to be classic CAN with 11-bit identifiers and little-endian
/// integer signals that fit their message and do not overlap.
#[derive(Debug, Clone, PartialEq)]
pub struct Database {
    messages: Vec<MessageDef>,
}

impl Database {
    /// Parses the embedded `dbc/rollplant.dbc`.
    pub fn embedded() -> Result<Self, DbcError> {
        Self::parse(EMBEDDED_DBC)
    }

    /// Parses DBC text.
    pub fn parse(text: &str) -> Result<Self, DbcError> {
        let dbc = can_dbc::Dbc::try_from(text).map_err(|e| DbcError::Parse(e.to_string()))?;
        let mut messages: Vec<MessageDef> = Vec::with_capacity(dbc.messages.len());
        for m in &dbc.messages {
            // Tools add this pseudo-message to hold signals that belong to no frame.
            if m.name == "VECTOR__INDEPENDENT_SIG_MSG" {
                continue;
            }
            let def = message_def(&dbc, m)?;
            if let Some(other) = messages.iter().find(|o| o.id == def.id) {
                return Err(DbcError::DuplicateId {
                    id: def.id,
                    first: other.name.clone(),
                    second: def.name,
                });
            }
            messages.push(def);
        }
        Ok(Self { messages })
    }

    /// The messages in DBC order.
    pub fn messages(&self) -> &[MessageDef] {
        &self.messages
    }

    /// Looks a message up by name.
    pub fn message(&self, name: &str) -> Result<&MessageDef, DbcError> {
        self.messages
            .iter()
            .find(|m| m.name == name)
            .ok_or_else(|| DbcError::MissingMessage(name.to_owned()))
    }

    /// Looks a message up by identifier.
    pub fn message_by_id(&self, id: u16) -> Option<&MessageDef> {
        self.messages.iter().find(|m| m.id == id)
    }
}

fn unsupported(message: &str, signal: &str, what: impl Into<String>) -> DbcError {
    DbcError::Unsupported {
        message: message.to_owned(),
        signal: signal.to_owned(),
        what: what.into(),
    }
}

fn numeric(v: NumericValue) -> f64 {
    match v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

fn message_def(dbc: &can_dbc::Dbc, m: &can_dbc::Message) -> Result<MessageDef, DbcError> {
    let id = match m.id {
        MessageId::Standard(id) if id <= MAX_STANDARD_ID => id,
        MessageId::Standard(id) => {
            return Err(unsupported(&m.name, "", format!("identifier 0x{id:X}")));
        }
        MessageId::Extended(_) => return Err(unsupported(&m.name, "", "an extended identifier")),
    };
    let dlc = u8::try_from(m.size)
        .ok()
        .filter(|&d| d <= 8)
        .ok_or_else(|| unsupported(&m.name, "", format!("a length of {} bytes", m.size)))?;
    let cycle_time = match dbc.resolved_message_attribute(m.id, CYCLE_TIME_ATTRIBUTE) {
        None => None,
        Some(AttributeValue::Uint(ms)) => Some(*ms),
        Some(AttributeValue::Int(ms)) if *ms >= 0 => Some(*ms as u64),
        Some(other) => {
            return Err(DbcError::WrongShape {
                message: m.name.clone(),
                what: format!("{CYCLE_TIME_ATTRIBUTE} {other:?} is not a whole number of ms"),
            });
        }
    }
    .filter(|&ms| ms > 0)
    .map(Duration::from_millis);

    let mut used: u64 = 0;
    let mut signals = Vec::with_capacity(m.signals.len());
    for s in &m.signals {
        if s.byte_order != ByteOrder::LittleEndian {
            return Err(unsupported(
                &m.name,
                &s.name,
                "big-endian (Motorola) byte order",
            ));
        }
        if s.multiplexer_indicator != MultiplexIndicator::Plain {
            return Err(unsupported(&m.name, &s.name, "multiplexing"));
        }
        if dbc.extended_value_type_for_signal(m.id, &s.name).is_some() {
            return Err(unsupported(
                &m.name,
                &s.name,
                "a float or double value type",
            ));
        }
        let start = u8::try_from(s.start_bit).unwrap_or(u8::MAX);
        let bits = u8::try_from(s.size).unwrap_or(u8::MAX);
        let layout = SignalLayout::new(
            start,
            bits,
            s.value_type == ValueType::Signed,
            (s.factor, s.offset),
            (numeric(s.min), numeric(s.max)),
        )
        .filter(|_| u16::from(start) + u16::from(bits) <= 8 * u16::from(dlc))
        .ok_or_else(|| {
            unsupported(
                &m.name,
                &s.name,
                format!(
                    "bits {}..{} with factor {} in a {dlc}-byte frame",
                    s.start_bit,
                    s.start_bit + s.size,
                    s.factor
                ),
            )
        })?;
        let mask = (u64::MAX >> (64 - u32::from(bits))) << start;
        if used & mask != 0 {
            return Err(DbcError::WrongShape {
                message: m.name.clone(),
                what: format!("signal {} overlaps another signal", s.name),
            });
        }
        used |= mask;
        let values = dbc
            .value_descriptions_for_signal(m.id, &s.name)
            .unwrap_or_default()
            .iter()
            .map(|v| (v.id, v.description.clone()))
            .collect();
        signals.push(SignalDef {
            name: s.name.clone(),
            unit: s.unit.clone(),
            layout,
            values,
        });
    }
    Ok(MessageDef {
        name: m.name.clone(),
        id,
        dlc,
        cycle_time,
        signals,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_dbc_loads_with_periods() {
        let db = Database::embedded().unwrap();
        assert_eq!(db.messages().len(), 9);
        let steer = db.message("STEER_CMD").unwrap();
        assert_eq!(steer.id(), 0x100);
        assert_eq!(steer.dlc(), 8);
        assert_eq!(steer.cycle_time(), Some(Duration::from_millis(1)));
        let angle = steer.signal("RoadWheelAngle").unwrap().layout();
        assert_eq!((angle.start_bit(), angle.bits()), (0, 20));
        assert_eq!(angle.range(), (-40.0, 40.0));
        assert_eq!(
            db.message("PLANT_STATUS").unwrap().cycle_time(),
            Some(Duration::from_millis(100))
        );
    }

    #[test]
    fn command_values_beyond_the_limits_are_encodable() {
        // So that a faulty ECU's value reaches the plant and is rejected as out of range,
        // instead of being unrepresentable (or wrapping into a valid-looking one).
        let db = Database::embedded().unwrap();
        for (message, signal, beyond) in [
            ("STEER_CMD", "RoadWheelAngle", 90.0),
            ("ABAR_CMD", "BarTorqueFront", 5000.0),
            ("ABAR_CMD", "BarTorqueRear", 5000.0),
            ("PLANT_CTRL", "SpeedSetpoint", 300.0),
        ] {
            let l = db
                .message(message)
                .unwrap()
                .signal(signal)
                .unwrap()
                .layout();
            let (lo, hi) = l.raw_span();
            let (min, max) = l.range();
            assert!(
                lo < min && hi > max,
                "{signal}: raw {lo}..{hi}, range {min}..{max}"
            );
            assert!(
                hi >= beyond && lo <= -beyond,
                "{signal} cannot carry {beyond}"
            );
            assert!(!l.in_range(beyond));
        }
    }

    const HEADER: &str = "VERSION \"\"\nNS_ :\nBS_:\nBU_: A\n";

    fn parse_with(body: &str) -> Result<Database, DbcError> {
        Database::parse(&format!("{HEADER}{body}\n"))
    }

    #[test]
    fn broken_text_is_a_parse_error() {
        let err = parse_with("BO_ 256 X: 8 A\n SG_ S : 0|8@1+ (1,0) [0|1 \"\" A").unwrap_err();
        assert!(matches!(err, DbcError::Parse(_)), "{err}");
    }

    #[test]
    fn rejects_what_the_codec_cannot_do() {
        let motorola =
            parse_with("BO_ 256 X: 8 A\n SG_ S : 7|8@0+ (1,0) [0|1] \"\" A").unwrap_err();
        assert!(motorola.to_string().contains("Motorola"), "{motorola}");
        let too_long =
            parse_with("BO_ 256 X: 2 A\n SG_ S : 8|16@1+ (1,0) [0|1] \"\" A").unwrap_err();
        assert!(too_long.to_string().contains("2-byte frame"), "{too_long}");
        let overlap = parse_with(
            "BO_ 256 X: 2 A\n SG_ S : 0|8@1+ (1,0) [0|1] \"\" A\n SG_ T : 4|8@1+ (1,0) [0|1] \"\" A",
        )
        .unwrap_err();
        assert!(overlap.to_string().contains("overlaps"), "{overlap}");
        let extended = parse_with("BO_ 2147483904 X: 8 A\n").unwrap_err();
        assert!(extended.to_string().contains("extended"), "{extended}");
        let dup = parse_with("BO_ 256 X: 8 A\n\nBO_ 256 Y: 8 A\n").unwrap_err();
        assert!(
            matches!(dup, DbcError::DuplicateId { id: 0x100, .. }),
            "{dup}"
        );
    }

    #[test]
    fn missing_names_are_named() {
        let db = parse_with("BO_ 256 X: 8 A\n SG_ S : 0|8@1+ (1,0) [0|1] \"\" A").unwrap();
        assert_eq!(
            db.message("Y").unwrap_err().to_string(),
            "DBC has no message Y"
        );
        assert_eq!(
            db.message("X")
                .unwrap()
                .signal("T")
                .unwrap_err()
                .to_string(),
            "DBC message X has no signal T"
        );
        assert_eq!(db.message("X").unwrap().cycle_time(), None);
    }
}
