//! Loads a DBC file into message and signal definitions the codec can use.
//!
//! The text is parsed once at start-up with the `can-dbc` crate (it reads every opendbc file
//! in `../shared/dbc/`); this module then resolves each signal to a [`SignalLayout`] (bit
//! positions, byte order, value type, scaling), each message to its identifier, length, frame
//! format (classic or CAN FD, from `VFrameFormat` or a length over 8), period
//! (`GenMsgCycleTime`) and multiplexing (simple `M`/`m<k>` and extended `SG_MUL_VAL_`). After
//! that the codec works on copied layouts and never looks at this module again.
//!
//! Parsing at run time rather than generating code at build time keeps the DBC the single
//! source of truth, gives a clear error naming the message and signal when a file cannot be
//! used, and lets a bench load the vehicle maker's own file.

use std::time::Duration;

use can_dbc::{
    AttributeDefinition, AttributeValue, AttributeValueType, ByteOrder as DbcOrder, MessageId,
    MultiplexIndicator, NumericValue, SignalExtendedValueType, ValueType,
};

use super::frame::{CLASSIC_MAX_LEN, CanId, FD_LENGTHS, FD_MAX_LEN};
use super::send_type::{self, SendKind, SendSpec};
use super::signal::{ByteOrder, LayoutError, SignalLayout, ValueKind};

/// The project's DBC, `dbc/rollplant.dbc`, as compiled into the binary.
pub const EMBEDDED_DBC: &str = include_str!("../../dbc/rollplant.dbc");

/// Name of the message attribute that holds a message's period in milliseconds.
pub const CYCLE_TIME_ATTRIBUTE: &str = "GenMsgCycleTime";

/// Name of the message attribute that says how a message is sent ([`SendKind`], by name).
pub const SEND_TYPE_ATTRIBUTE: &str = "GenMsgSendType";

/// Name of the signal attribute that holds a signal's raw start value.
pub const START_VALUE_ATTRIBUTE: &str = "GenSigStartValue";

/// Why a DBC could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DbcError {
    /// The text is not valid DBC.
    #[error("DBC does not parse: {0}")]
    Parse(String),
    /// A message or signal cannot be encoded as written.
    #[error("DBC message {message}{}: {what}", signal_suffix(signal))]
    Unusable {
        /// Message name.
        message: String,
        /// Signal name, empty when the message itself is the problem.
        signal: String,
        /// What is wrong.
        what: String,
    },
    /// Two messages share an identifier.
    #[error("DBC messages {first} and {second} share the identifier {id}")]
    DuplicateId {
        /// The identifier.
        id: CanId,
        /// The first message with it.
        first: String,
        /// The second message with it.
        second: String,
    },
    /// No message of that name.
    #[error("DBC has no message {0}")]
    MissingMessage(String),
    /// No signal of that name in the message.
    #[error("DBC message {message} has no signal {signal}")]
    MissingSignal {
        /// Message name.
        message: String,
        /// Signal name.
        signal: String,
    },
}

fn signal_suffix(signal: &str) -> String {
    if signal.is_empty() {
        String::new()
    } else {
        format!(" signal {signal}")
    }
}

fn unusable(message: &str, signal: &str, what: impl Into<String>) -> DbcError {
    DbcError::Unusable {
        message: message.to_owned(),
        signal: signal.to_owned(),
        what: what.into(),
    }
}

/// When a multiplexed signal is in the frame: its multiplexor (switch) signal holds one of
/// the listed values.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MuxCondition {
    /// Index of the multiplexor signal in the message.
    pub switch: usize,
    /// Inclusive ranges of the switch's raw value.
    pub ranges: Vec<(u64, u64)>,
}

impl MuxCondition {
    /// Whether the switch value `raw` selects the signal.
    pub fn selects(&self, raw: u64) -> bool {
        self.ranges.iter().any(|&(lo, hi)| (lo..=hi).contains(&raw))
    }
}

/// A signal as the DBC defines it.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalDef {
    name: String,
    unit: String,
    layout: SignalLayout,
    values: Vec<(i64, String)>,
    start_raw: Option<f64>,
    multiplexor: bool,
    multiplexed: Option<MuxCondition>,
}

impl SignalDef {
    /// The signal's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The unit string of the physical value (deg, km/h, N m, ...).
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

    /// The raw start value (`GenSigStartValue`), if the DBC gives one.
    pub fn start_raw(&self) -> Option<f64> {
        self.start_raw
    }

    /// Whether other signals of the message are multiplexed by this one.
    pub fn is_multiplexor(&self) -> bool {
        self.multiplexor
    }

    /// When the signal is in the frame, if it is multiplexed.
    pub fn multiplexed(&self) -> Option<&MuxCondition> {
        self.multiplexed.as_ref()
    }
}

/// A message as the DBC defines it.
#[derive(Debug, Clone, PartialEq)]
pub struct MessageDef {
    name: String,
    id: CanId,
    len: usize,
    fd: bool,
    brs: bool,
    cycle_time: Option<Duration>,
    send: SendSpec,
    transmitter: Option<String>,
    signals: Vec<SignalDef>,
}

impl MessageDef {
    /// The message's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The identifier.
    pub fn id(&self) -> CanId {
        self.id
    }

    /// The DBC's length in bytes.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the DBC gives the message no data bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes on the wire: the DBC's length, for CAN FD rounded up to the next length a DLC
    /// code gives.
    pub fn frame_len(&self) -> usize {
        if self.fd {
            FD_LENGTHS
                .into_iter()
                .find(|&l| l >= self.len)
                .unwrap_or(FD_MAX_LEN)
        } else {
            self.len
        }
    }

    /// Whether the message is sent as a CAN FD frame.
    pub fn is_fd(&self) -> bool {
        self.fd
    }

    /// Whether a CAN FD frame switches bit rate (`CANFD_BRS`, default yes).
    pub fn bitrate_switch(&self) -> bool {
        self.brs
    }

    /// The `GenMsgCycleTime` period; `None` when the attribute is absent or 0.
    pub fn cycle_time(&self) -> Option<Duration> {
        self.cycle_time
    }

    /// How the DBC says the message is sent (`GenMsgSendType` and its timing attributes).
    pub fn send(&self) -> &SendSpec {
        &self.send
    }

    /// The node that sends it (`BO_`'s transmitter; `None` for `Vector__XXX`).
    pub fn transmitter(&self) -> Option<&str> {
        self.transmitter.as_deref()
    }

    /// The signals in DBC order.
    pub fn signals(&self) -> &[SignalDef] {
        &self.signals
    }

    /// Looks a signal up by name.
    pub fn signal(&self, name: &str) -> Result<&SignalDef, DbcError> {
        self.signal_index(name).map(|i| &self.signals[i])
    }

    /// The index of a signal by name.
    pub fn signal_index(&self, name: &str) -> Result<usize, DbcError> {
        self.signals
            .iter()
            .position(|s| s.name == name)
            .ok_or_else(|| DbcError::MissingSignal {
                message: self.name.clone(),
                signal: name.to_owned(),
            })
    }

    /// Whether signal `index` is in a frame with these data bytes: it is not multiplexed, or
    /// its multiplexor is in the frame and holds a value that selects it.
    pub fn is_present(&self, index: usize, data: &[u8]) -> bool {
        // Chains of multiplexors are at most as long as the signal list (checked at load).
        let mut i = index;
        for _ in 0..=self.signals.len() {
            match &self.signals[i].multiplexed {
                None => return true,
                Some(c) => {
                    if !c.selects(self.signals[c.switch].layout.get_bits(data)) {
                        return false;
                    }
                    i = c.switch;
                }
            }
        }
        false
    }
}

/// All messages of a DBC.
#[derive(Debug, Clone, PartialEq)]
pub struct Database {
    messages: Vec<MessageDef>,
    nodes: Vec<String>,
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
        let nodes = dbc.nodes.iter().map(|n| n.0.clone()).collect();
        Ok(Self { messages, nodes })
    }

    /// The nodes of the `BU_` line, in DBC order.
    pub fn nodes(&self) -> &[String] {
        &self.nodes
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
    pub fn message_by_id(&self, id: CanId) -> Option<&MessageDef> {
        self.messages.iter().find(|m| m.id == id)
    }
}

/// The text of a DBC file: UTF-8 when it is valid UTF-8, else Latin-1 (vehicle makers' files
/// are often in a Windows code page; their identifiers and numbers are ASCII either way).
pub fn decode_text(bytes: &[u8]) -> String {
    match std::str::from_utf8(bytes) {
        Ok(s) => s.to_owned(),
        Err(_) => bytes.iter().map(|&b| char::from(b)).collect(),
    }
}

fn numeric(v: &NumericValue) -> f64 {
    match *v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

fn attribute_number(v: &AttributeValue) -> Option<f64> {
    match v {
        AttributeValue::Uint(u) => Some(*u as f64),
        AttributeValue::Int(i) => Some(*i as f64),
        AttributeValue::Double(d) => Some(*d),
        AttributeValue::String(s) => s.trim().parse().ok(),
    }
}

/// The name an enum attribute's value stands for (by index into the `BA_DEF_` list, or as
/// written when quoted).
fn enum_attribute(dbc: &can_dbc::Dbc, name: &str, value: &AttributeValue) -> Option<String> {
    if let AttributeValue::String(s) = value {
        return Some(s.clone());
    }
    let index = attribute_number(value)? as usize;
    dbc.attribute_definitions.iter().find_map(|d| match d {
        AttributeDefinition::Message(n, AttributeValueType::Enum(names)) if n == name => {
            names.get(index).cloned()
        }
        _ => None,
    })
}

fn message_def(dbc: &can_dbc::Dbc, m: &can_dbc::Message) -> Result<MessageDef, DbcError> {
    let id = match m.id {
        MessageId::Standard(id) => CanId::standard(id),
        MessageId::Extended(id) => CanId::extended(id),
    }
    .ok_or_else(|| unusable(&m.name, "", format!("identifier 0x{:X}", m.id.raw())))?;
    let format = dbc
        .resolved_message_attribute(m.id, "VFrameFormat")
        .and_then(|v| enum_attribute(dbc, "VFrameFormat", v));
    let len = usize::try_from(m.size).unwrap_or(usize::MAX);
    let fd = format.as_deref().is_some_and(|f| f.ends_with("_FD")) || len > CLASSIC_MAX_LEN;
    if len > FD_MAX_LEN {
        return Err(unusable(&m.name, "", format!("a length of {len} bytes")));
    }
    let brs = dbc
        .resolved_message_attribute(m.id, "CANFD_BRS")
        .and_then(|v| enum_attribute(dbc, "CANFD_BRS", v))
        .is_none_or(|v| v != "0");
    let cycle_time = match dbc.resolved_message_attribute(m.id, CYCLE_TIME_ATTRIBUTE) {
        None => None,
        Some(v) => match attribute_number(v) {
            Some(ms) if ms >= 0.0 && ms.is_finite() => Some(ms),
            _ => {
                return Err(unusable(
                    &m.name,
                    "",
                    format!("{CYCLE_TIME_ATTRIBUTE} {v:?} is not a number of ms"),
                ));
            }
        },
    }
    .filter(|&ms| ms > 0.0)
    .map(|ms| Duration::from_secs_f64(ms / 1e3));
    let send = send_spec(dbc, m)?;

    let mut signals = Vec::with_capacity(m.signals.len());
    for s in &m.signals {
        signals.push(signal_def(dbc, m, s, len)?);
    }
    resolve_multiplexing(dbc, m, &mut signals)?;
    check_overlaps(&m.name, &signals, len)?;
    Ok(MessageDef {
        name: m.name.clone(),
        id,
        len,
        fd,
        brs,
        cycle_time,
        send,
        transmitter: m.transmitter.clone(),
        signals,
    })
}

/// The message's send attributes ([`SendSpec`]); a timing attribute that is not a number of
/// ms is an error naming it.
fn send_spec(dbc: &can_dbc::Dbc, m: &can_dbc::Message) -> Result<SendSpec, DbcError> {
    let kind_name = dbc
        .resolved_message_attribute(m.id, SEND_TYPE_ATTRIBUTE)
        .and_then(|v| enum_attribute(dbc, SEND_TYPE_ATTRIBUTE, v));
    let ms = |name: &str| -> Result<Option<Duration>, DbcError> {
        match dbc.resolved_message_attribute(m.id, name) {
            None => Ok(None),
            Some(v) => attribute_number(v)
                .and_then(send_type::millis)
                .map(Some)
                .ok_or_else(|| {
                    unusable(&m.name, "", format!("{name} {v:?} is not a number of ms"))
                }),
        }
    };
    let repetitions = match dbc.resolved_message_attribute(m.id, "GenMsgNrOfRepetition") {
        None => 1,
        Some(v) => match attribute_number(v) {
            Some(n) if n.is_finite() && (0.0..=1e6).contains(&n) => (n as u32).max(1),
            _ => {
                return Err(unusable(
                    &m.name,
                    "",
                    format!("GenMsgNrOfRepetition {v:?} is not a count"),
                ));
            }
        },
    };
    Ok(SendSpec {
        kind: kind_name.as_deref().and_then(SendKind::from_name),
        kind_name,
        cycle_fast: ms("GenMsgCycleTimeFast")?.filter(|d| !d.is_zero()),
        start_delay: ms("GenMsgStartDelayTime")?.unwrap_or_default(),
        min_gap: ms("GenMsgDelayTime")?.unwrap_or_default(),
        repetitions,
    })
}

fn signal_def(
    dbc: &can_dbc::Dbc,
    m: &can_dbc::Message,
    s: &can_dbc::Signal,
    len: usize,
) -> Result<SignalDef, DbcError> {
    let kind = match dbc.extended_value_type_for_signal(m.id, &s.name) {
        Some(SignalExtendedValueType::IEEEfloat32Bit) => ValueKind::Float32,
        Some(SignalExtendedValueType::IEEEdouble64bit) => ValueKind::Float64,
        _ if s.value_type == ValueType::Signed => ValueKind::Signed,
        _ => ValueKind::Unsigned,
    };
    let order = match s.byte_order {
        DbcOrder::LittleEndian => ByteOrder::Intel,
        DbcOrder::BigEndian => ByteOrder::Motorola,
    };
    let (min, max) = (numeric(&s.min), numeric(&s.max));
    let range = (min != 0.0 || max != 0.0).then_some((min, max));
    let start = u16::try_from(s.start_bit).unwrap_or(u16::MAX);
    let bits = u16::try_from(s.size).unwrap_or(u16::MAX);
    let layout = SignalLayout::new((start, bits), order, kind, (s.factor, s.offset), range, len)
        .map_err(|e: LayoutError| unusable(&m.name, &s.name, e.to_string()))?;
    let values = dbc
        .value_descriptions_for_signal(m.id, &s.name)
        .unwrap_or_default()
        .iter()
        .map(|v| (v.id, v.description.clone()))
        .collect();
    let start_raw = dbc
        .signal_attribute(m.id, &s.name, START_VALUE_ATTRIBUTE)
        .or_else(|| dbc.attribute_default(START_VALUE_ATTRIBUTE))
        .and_then(attribute_number);
    Ok(SignalDef {
        name: s.name.clone(),
        unit: s.unit.clone(),
        layout,
        values,
        start_raw,
        multiplexor: false,
        multiplexed: None,
    })
}

/// Simple multiplexing (`M` and `m<k>`), refined by `SG_MUL_VAL_` where the DBC has it.
fn resolve_multiplexing(
    dbc: &can_dbc::Dbc,
    m: &can_dbc::Message,
    signals: &mut [SignalDef],
) -> Result<(), DbcError> {
    let switches: Vec<usize> = m
        .signals
        .iter()
        .enumerate()
        .filter(|(_, s)| {
            matches!(
                s.multiplexer_indicator,
                MultiplexIndicator::Multiplexor
                    | MultiplexIndicator::MultiplexorAndMultiplexedSignal(_)
            )
        })
        .map(|(i, _)| i)
        .collect();
    for &i in &switches {
        signals[i].multiplexor = true;
        if signals[i].layout.is_float() {
            return Err(unusable(&m.name, &signals[i].name, "a float multiplexor"));
        }
    }
    let extended: Vec<_> = dbc
        .extended_multiplex
        .iter()
        .filter(|x| x.message_id == m.id)
        .collect();
    for (i, s) in m.signals.iter().enumerate() {
        let value = match s.multiplexer_indicator {
            MultiplexIndicator::MultiplexedSignal(v)
            | MultiplexIndicator::MultiplexorAndMultiplexedSignal(v) => v,
            _ => continue,
        };
        let condition = if let Some(x) = extended.iter().find(|x| x.signal_name == s.name) {
            let switch = m
                .signals
                .iter()
                .position(|o| o.name == x.multiplexor_signal_name)
                .filter(|p| switches.contains(p))
                .ok_or_else(|| {
                    unusable(
                        &m.name,
                        &s.name,
                        format!(
                            "SG_MUL_VAL_ names {} as its multiplexor, which is not one",
                            x.multiplexor_signal_name
                        ),
                    )
                })?;
            MuxCondition {
                switch,
                ranges: x
                    .mappings
                    .iter()
                    .map(|r| (r.min_value, r.max_value))
                    .collect(),
            }
        } else {
            // Without SG_MUL_VAL_ the message must have exactly one plain multiplexor.
            let plain: Vec<usize> = switches
                .iter()
                .copied()
                .filter(|&k| m.signals[k].multiplexer_indicator == MultiplexIndicator::Multiplexor)
                .collect();
            match plain.as_slice() {
                [switch] => MuxCondition {
                    switch: *switch,
                    ranges: vec![(value, value)],
                },
                _ => {
                    return Err(unusable(
                        &m.name,
                        &s.name,
                        format!(
                            "multiplexed signal without SG_MUL_VAL_ in a message with {} plain \
                             multiplexors (needs exactly one)",
                            plain.len()
                        ),
                    ));
                }
            }
        };
        if condition.switch == i {
            return Err(unusable(&m.name, &s.name, "multiplexed by itself"));
        }
        signals[i].multiplexed = Some(condition);
    }
    // No cycles: following the switches from any signal ends at a plain one.
    for i in 0..signals.len() {
        let mut k = i;
        let mut steps = 0;
        while let Some(c) = &signals[k].multiplexed {
            k = c.switch;
            steps += 1;
            if steps > signals.len() {
                return Err(unusable(&m.name, &signals[i].name, "a multiplexor cycle"));
            }
        }
    }
    Ok(())
}

/// Signals that can be in a frame together must not share bits. Two signals can be together
/// unless both are multiplexed by the same switch with disjoint values.
fn check_overlaps(message: &str, signals: &[SignalDef], len: usize) -> Result<(), DbcError> {
    let bits_of = |s: &SignalDef| {
        let mut used = [0u64; FD_MAX_LEN / 8];
        let mut data = [0u8; FD_MAX_LEN];
        s.layout.put_bits(&mut data[..len], u64::MAX);
        for (k, byte) in data.iter().enumerate() {
            used[k / 8] |= u64::from(*byte) << (8 * (k % 8));
        }
        used
    };
    let exclusive = |a: &SignalDef, b: &SignalDef| match (&a.multiplexed, &b.multiplexed) {
        (Some(x), Some(y)) if x.switch == y.switch => !x
            .ranges
            .iter()
            .any(|&(lo, hi)| y.ranges.iter().any(|&(l, h)| lo <= h && l <= hi)),
        _ => false,
    };
    let masks: Vec<_> = signals.iter().map(bits_of).collect();
    for (i, a) in signals.iter().enumerate() {
        for (j, b) in signals.iter().enumerate().skip(i + 1) {
            let shared = masks[i].iter().zip(&masks[j]).any(|(x, y)| x & y != 0);
            if shared && !exclusive(a, b) {
                return Err(unusable(
                    message,
                    &b.name,
                    format!("overlaps signal {}", a.name),
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_dbc_loads_with_periods() {
        let db = Database::embedded().unwrap();
        assert_eq!(db.messages().len(), 11);
        let steer = db.message("STEER_CMD").unwrap();
        assert_eq!(steer.id(), CanId::standard(0x100).unwrap());
        assert_eq!(steer.len(), 8);
        assert!(!steer.is_fd());
        assert_eq!(steer.cycle_time(), Some(Duration::from_millis(1)));
        let angle = steer.signal("RoadWheelAngle").unwrap().layout();
        assert_eq!((angle.start_bit(), angle.bits()), (0, 20));
        assert_eq!(angle.range(), Some((-40.0, 40.0)));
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
            let (min, max) = l.range().unwrap();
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
    fn rejects_what_cannot_be_encoded() {
        let too_long =
            parse_with("BO_ 256 X: 2 A\n SG_ S : 8|16@1+ (1,0) [0|1] \"\" A").unwrap_err();
        assert!(too_long.to_string().contains("2-byte frame"), "{too_long}");
        let overlap = parse_with(
            "BO_ 256 X: 2 A\n SG_ S : 0|8@1+ (1,0) [0|1] \"\" A\n SG_ T : 4|8@1+ (1,0) [0|1] \"\" A",
        )
        .unwrap_err();
        assert!(overlap.to_string().contains("overlaps"), "{overlap}");
        let dup = parse_with("BO_ 256 X: 8 A\n\nBO_ 256 Y: 8 A\n").unwrap_err();
        assert!(matches!(dup, DbcError::DuplicateId { .. }), "{dup}");
        let float16 = parse_with(
            "BO_ 256 X: 8 A\n SG_ S : 0|16@1- (1,0) [0|0] \"\" A\n\nSIG_VALTYPE_ 256 S : 1;",
        )
        .unwrap_err();
        assert!(float16.to_string().contains("16 bits"), "{float16}");
    }

    #[test]
    fn extended_ids_fd_and_motorola_load() {
        let db = parse_with(
            "BO_ 2147483904 X: 12 A\n SG_ S : 7|12@0- (-0.5,10) [-100|100] \"deg\" A\n\n\
             BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";\n\
             BA_ \"VFrameFormat\" BO_ 2147483904 3;\n",
        )
        .unwrap();
        let x = db.message("X").unwrap();
        assert_eq!(x.id(), CanId::extended(0x100).unwrap());
        assert!(x.is_fd());
        assert_eq!((x.len(), x.frame_len()), (12, 12));
        let s = x.signal("S").unwrap().layout();
        assert_eq!(s.byte_order(), ByteOrder::Motorola);
        assert_eq!((s.factor(), s.offset()), (-0.5, 10.0));
    }

    #[test]
    fn simple_and_extended_multiplexing() {
        let db = parse_with(
            "BO_ 256 X: 8 A\n SG_ M M : 0|8@1+ (1,0) [0|0] \"\" A\n SG_ P m1 : 8|8@1+ (1,0) [0|0] \"\" A\n \
             SG_ Q m2 : 8|16@1+ (1,0) [0|0] \"\" A\n\n\
             BO_ 257 Y: 8 A\n SG_ M M : 0|8@1+ (1,0) [0|0] \"\" A\n SG_ N m1M : 8|8@1+ (1,0) [0|0] \"\" A\n \
             SG_ R m5 : 16|8@1+ (1,0) [0|0] \"\" A\n\n\
             SG_MUL_VAL_ 257 N M 1-1;\nSG_MUL_VAL_ 257 R N 5-7, 9-9;\n",
        )
        .unwrap();
        let x = db.message("X").unwrap();
        assert!(x.signal("M").unwrap().is_multiplexor());
        assert!(x.is_present(1, &[1, 0, 0, 0, 0, 0, 0, 0]));
        assert!(!x.is_present(2, &[1, 0, 0, 0, 0, 0, 0, 0]));
        assert!(x.is_present(2, &[2, 0, 0, 0, 0, 0, 0, 0]));
        let y = db.message("Y").unwrap();
        let r = y.signal_index("R").unwrap();
        assert!(y.is_present(r, &[1, 6, 0, 0, 0, 0, 0, 0]));
        assert!(y.is_present(r, &[1, 9, 0, 0, 0, 0, 0, 0]));
        assert!(!y.is_present(r, &[1, 8, 0, 0, 0, 0, 0, 0]));
        assert!(!y.is_present(r, &[2, 6, 0, 0, 0, 0, 0, 0]));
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

    #[test]
    fn send_types_and_their_timing_come_from_the_attributes_or_their_defaults() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/dbc/opendbc/ford_lincoln_base_pt.dbc"
        );
        let db = Database::parse(&decode_text(&std::fs::read(path).unwrap())).unwrap();
        let count = |k: SendKind| {
            db.messages()
                .iter()
                .filter(|m| m.send().kind == Some(k))
                .count()
        };
        // As cantools counts them (tests/codec_cantools.rs compares every message's name).
        assert_eq!(count(SendKind::Cyclic), 104);
        assert_eq!(count(SendKind::OnEvent), 90);
        assert_eq!(count(SendKind::CyclicAndOnEvent), 46);
        assert_eq!(count(SendKind::NotSent), 91);
        // The defaults of BA_DEF_DEF_: 20 ms between event frames, one repetition.
        let m = &db.messages()[0];
        assert_eq!(m.send().min_gap, Duration::from_millis(20));
        assert_eq!(m.send().repetitions, 1);
        assert_eq!(m.send().start_delay, Duration::ZERO);
        // 28 messages give their own 10 ms.
        let ten = db
            .messages()
            .iter()
            .filter(|m| m.send().min_gap == Duration::from_millis(10))
            .count();
        assert_eq!(ten, 28);
        // The project's DBC says nothing about it.
        let own = Database::embedded().unwrap();
        assert!(
            own.messages()
                .iter()
                .all(|m| m.send() == &SendSpec::default())
        );
    }
}
