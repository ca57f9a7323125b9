//! Bus profiles: which DBC the plant speaks and which signal carries each plant quantity.
//!
//! A profile is a TOML file (`hil-config/bus/rollplant.toml` is the default, compiled into the
//! binary with `dbc/rollplant.dbc`):
//!
//! ```toml
//! dbc = "../../dbc/rollplant.dbc"        # relative to this file
//! steering_ratio = 16.0                  # for steering_wheel_angle_deg (optional)
//! [inputs.road_wheel_angle_deg]          # a plant input (see quantity::Input)
//! signal = "STEER_CMD.RoadWheelAngle"    # MESSAGE.SIGNAL
//! factor = 1.0                           # plant value = factor * signal value + offset
//! offset = 0.0
//! # sign = "AngleSign"                   # sign-magnitude: a 1-bit signal of the same message
//!                                        #   holds the sign (1 = negative)
//! timeout_s = 0.05                       # no valid frame for this long: CommandTimeout
//! [outputs.roll_angle_deg]               # a plant output (see quantity::Output); a list of
//! signal = "ROLL_STATE.RollAngle"        #   tables maps it onto several signals
//! [e2e."STEER_CMD"]
//! profile = "crc8_sae_j1850"             # none | crc8_sae_j1850 | autosar_p1 | autosar_p2 | xor8 | sum8
//! counter = "Counter"
//! checksum = "Checksum"
//! data_id = 0                            # autosar_p1; autosar_p2 takes data_ids = [16 values]
//! max_delta_counter = 1                  # largest counter step accepted (AUTOSAR MaxDeltaCounter)
//! [messages."ROLL_STATE"]
//! period_s = 0.001                       # overrides GenMsgCycleTime
//! ```
//!
//! Loading checks everything a run would trip over and fails naming the file, the key and the
//! reason; [`BusProfile::warnings`] lists what is allowed but worth a look (a signal whose range
//! clips the quantity, a unit that differs). After loading, the plant and the ECU use the
//! [`MessageMap`]s: inputs are what the ECU sends and the plant reads, outputs the reverse.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

use super::ecu_messages::{self, EcuMessages, EcuSpec, Watched};
use super::message_map::{Affine, Binding, MessageMap, Protected};
use super::quantity::{Input, InputValues, Kind, Output, OutputValues, Values};
use super::restbus::{MessageOverride, RestbusSpec, Schedule, SendOverride};
use crate::can::bus_load::{Bitrate, FrameBits, message_load};
use crate::can::dbc::{Database, DbcError, EMBEDDED_DBC, MessageDef};
use crate::can::e2e::{Profile, Protection};
use crate::can::{ByteOrder, ValueKind};
use crate::can::{CanId, FD_MAX_LEN, Frame, SignalLayout};

/// The default profile, as compiled into the binary.
pub const DEFAULT_PROFILE: &str = include_str!("../../hil-config/bus/rollplant.toml");

/// The default profile's path in the repository (for messages and `bus check`).
pub const DEFAULT_PROFILE_PATH: &str = "hil-config/bus/rollplant.toml";

/// A profile that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// A file could not be read.
    #[error("cannot read {file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// The DBC the profile's `dbc` key names could not be read.
    #[error(
        "{file}: `dbc = \"{dbc}\"`: cannot read {path} (the path is relative to the profile's \
         folder): {source}"
    )]
    DbcMissing {
        /// The profile.
        file: String,
        /// The `dbc` key's value.
        dbc: String,
        /// The path it resolved to.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not valid TOML, or keys the profile does not have.
    #[error("{file}: {source}")]
    Toml {
        /// The file.
        file: String,
        /// The parser's message (it names the key and line).
        source: toml::de::Error,
    },
    /// The DBC the profile names cannot be used.
    #[error("{file}: {source}")]
    Dbc {
        /// The DBC file.
        file: String,
        /// Why.
        source: DbcError,
    },
    /// A key's value cannot be used.
    #[error("{file}: `{key}`: {reason}")]
    Key {
        /// The profile file.
        file: String,
        /// Dotted key.
        key: String,
        /// Why.
        reason: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    dbc: String,
    #[serde(default)]
    steering_ratio: Option<f64>,
    #[serde(default)]
    inputs: BTreeMap<String, toml::Value>,
    #[serde(default)]
    outputs: BTreeMap<String, toml::Value>,
    #[serde(default)]
    e2e: BTreeMap<String, E2eFile>,
    #[serde(default)]
    messages: BTreeMap<String, MessageFile>,
    #[serde(default)]
    restbus: Option<RestbusSpec>,
    #[serde(default)]
    ecu: Option<EcuSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Mapping {
    signal: String,
    #[serde(default)]
    sign: Option<String>,
    #[serde(default = "one")]
    factor: f64,
    #[serde(default)]
    offset: f64,
    #[serde(default)]
    timeout_s: Option<f64>,
}

fn one() -> f64 {
    1.0
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct E2eFile {
    profile: Profile,
    counter: Option<String>,
    checksum: Option<String>,
    #[serde(default)]
    data_id: u16,
    #[serde(default)]
    data_ids: Option<Vec<u8>>,
    #[serde(default)]
    max_delta_counter: Option<i64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MessageFile {
    period_s: Option<f64>,
}

/// Where a quantity is mapped, for reports.
#[derive(Debug, Clone, PartialEq)]
pub struct MappingInfo {
    /// The quantity's profile name.
    pub quantity: &'static str,
    /// The quantity's unit.
    pub unit: &'static str,
    /// The message.
    pub message: String,
    /// Its identifier.
    pub id: CanId,
    /// Whether the frame is CAN FD.
    pub fd: bool,
    /// The signal.
    pub signal: String,
    /// The DBC's unit of the signal.
    pub signal_unit: String,
    /// Intel or Motorola.
    pub byte_order: ByteOrder,
    /// What the bits hold.
    pub value_kind: ValueKind,
    /// The range the signal can carry, in the quantity's unit (low, high).
    pub range: (f64, f64),
    /// One raw step in the quantity's unit (0 for float signals).
    pub resolution: f64,
    /// The message period.
    pub period: Duration,
    /// The input's timeout, if supervised.
    pub timeout: Option<Duration>,
}

/// A message the plant sends, as a fault names it ([`BusProfile::sent_message`]).
#[derive(Debug, Clone, Copy)]
pub struct SentMessage<'a> {
    /// Its name in the DBC.
    pub name: &'a str,
    /// Its identifier.
    pub id: CanId,
    /// Its counter and checksum, if protected.
    pub protected: Option<&'a Protected>,
    /// Whether it is one of the restbus's (else one of the plant's outputs).
    pub restbus: bool,
}

/// A loaded, checked bus profile.
#[derive(Debug, Clone)]
pub struct BusProfile {
    file: String,
    dbc_file: String,
    db: Database,
    inputs: Vec<MessageMap>,
    outputs: Vec<MessageMap>,
    input_timeouts: [Option<Duration>; Input::COUNT],
    steering_ratio: f64,
    mappings: Vec<(bool, MappingInfo)>,
    warnings: Vec<String>,
    restbus: Schedule,
    ecu: EcuMessages,
}

/// The steering ratio used when a profile gives none: 16:1, the ratio the shipped steering
/// rules were generated with (`scripts/gen-maneuvers.py`).
pub const DEFAULT_STEERING_RATIO: f64 = 16.0;

impl BusProfile {
    /// The default profile and DBC, as compiled into the binary.
    pub fn embedded() -> Result<Self, ProfileError> {
        Self::from_parts(
            DEFAULT_PROFILE_PATH,
            DEFAULT_PROFILE,
            "dbc/rollplant.dbc",
            EMBEDDED_DBC,
        )
    }

    /// Loads a profile file (`None`: the default, compiled in) and the DBC it names, relative
    /// to the profile's folder.
    pub fn load(path: Option<&Path>) -> Result<Self, ProfileError> {
        let Some(path) = path else {
            return Self::embedded();
        };
        let file = path.display().to_string();
        let text = read(path)?;
        let dbc_name = parse_file(&file, &text)?.dbc;
        let dbc_path: PathBuf = path
            .parent()
            .unwrap_or_else(|| Path::new("."))
            .join(&dbc_name);
        let dbc_text =
            std::fs::read_to_string(&dbc_path).map_err(|source| ProfileError::DbcMissing {
                file: file.clone(),
                dbc: dbc_name.clone(),
                path: dbc_path.display().to_string(),
                source,
            })?;
        Self::from_parts(&file, &text, &dbc_path.display().to_string(), &dbc_text)
    }

    /// Builds a profile from its text and the DBC's text; the names are for errors.
    pub fn from_parts(
        file: &str,
        text: &str,
        dbc_file: &str,
        dbc_text: &str,
    ) -> Result<Self, ProfileError> {
        let f = parse_file(file, text)?;
        let db = Database::parse(dbc_text).map_err(|source| ProfileError::Dbc {
            file: dbc_file.to_owned(),
            source,
        })?;
        Builder::new(file, &db).build(f, dbc_file)
    }

    /// The profile file's name.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// The restbus (`[restbus]`): the DBC's messages the plant sends for the nodes that are
    /// not at the bench; empty without the table.
    pub fn restbus(&self) -> &Schedule {
        &self.restbus
    }

    /// The ECU's own messages the plant supervises (`[ecu]`) besides the commands it reads;
    /// empty without the table.
    pub fn ecu(&self) -> &EcuMessages {
        &self.ecu
    }

    /// The DBC file's name.
    pub fn dbc_file(&self) -> &str {
        &self.dbc_file
    }

    /// The parsed DBC.
    pub fn database(&self) -> &Database {
        &self.db
    }

    /// Messages that carry inputs (the ECU sends them, the plant reads them).
    pub fn inputs(&self) -> &[MessageMap] {
        &self.inputs
    }

    /// Messages that carry outputs (the plant publishes them, the ECU reads them).
    pub fn outputs(&self) -> &[MessageMap] {
        &self.outputs
    }

    /// Message `k` the plant sends, as faults name it: output `k` for `k` below the number of
    /// outputs, then the restbus's messages in its order.
    pub fn sent_message(&self, k: usize) -> Option<SentMessage<'_>> {
        match self.outputs.get(k) {
            Some(m) => Some(SentMessage {
                name: m.name(),
                id: m.id(),
                protected: m.protected(),
                restbus: false,
            }),
            None => self
                .restbus
                .messages
                .get(k - self.outputs.len())
                .map(|m| SentMessage {
                    name: &m.name,
                    id: m.id,
                    protected: m.protected.as_ref(),
                    restbus: true,
                }),
        }
    }

    /// The index [`sent_message`](Self::sent_message) gives the message named `name` (an
    /// output, else a restbus message).
    pub fn sent_message_named(&self, name: &str) -> Option<usize> {
        self.outputs
            .iter()
            .position(|m| m.name() == name)
            .or_else(|| {
                self.restbus
                    .messages
                    .iter()
                    .position(|m| m.name == name)
                    .map(|k| k + self.outputs.len())
            })
    }

    /// The index [`sent_message`](Self::sent_message) gives the message with identifier `id`.
    pub fn sent_message_with_id(&self, id: CanId) -> Option<usize> {
        self.outputs.iter().position(|m| m.id() == id).or_else(|| {
            self.restbus
                .messages
                .iter()
                .position(|m| m.id == id)
                .map(|k| k + self.outputs.len())
        })
    }

    /// The timeout of an input, if supervised.
    pub fn input_timeout(&self, q: Input) -> Option<Duration> {
        self.input_timeouts[q.index()]
    }

    /// Index into [`inputs`](Self::inputs) of the message that carries `q`, if mapped.
    pub fn input_message(&self, q: Input) -> Option<usize> {
        self.inputs.iter().position(|m| m.carries(q.index()))
    }

    /// The identifier of the input message that carries `q`, if mapped.
    pub fn input_id(&self, q: Input) -> Option<CanId> {
        self.input_message(q).map(|k| self.inputs[k].id())
    }

    /// Index into [`outputs`](Self::outputs) of the first message that carries `q`, if mapped.
    pub fn output_message(&self, q: Output) -> Option<usize> {
        self.outputs.iter().position(|m| m.carries(q.index()))
    }

    /// Decodes a frame of one of the output messages: the message's index and the values it
    /// carries (NaN elsewhere); `None` for another identifier or a frame that does not decode.
    pub fn decode_output(&self, frame: &Frame) -> Option<(usize, OutputValues)> {
        decode_by_id(&self.outputs, frame)
    }

    /// Decodes a frame of one of the input messages, like [`decode_output`](Self::decode_output)
    /// (no counter or rate supervision: that is [`super::supervision`]'s).
    pub fn decode_input(&self, frame: &Frame) -> Option<(usize, InputValues)> {
        decode_by_id(&self.inputs, frame)
    }

    /// Handwheel angle per road-wheel angle.
    pub fn steering_ratio(&self) -> f64 {
        self.steering_ratio
    }

    /// Every mapping, inputs first (`true`), for reports.
    pub fn mappings(&self) -> &[(bool, MappingInfo)] {
        &self.mappings
    }

    /// What is allowed but worth a look, one line each.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The map as `rollplant bus check` prints it: one line per mapped quantity, then the
    /// protected messages and the warnings.
    pub fn report(&self) -> String {
        use std::fmt::Write;
        let mut t = format!("{} on {}\n", self.file, self.dbc_file);
        let _ = writeln!(
            t,
            "{:<3} {:<26} {:<24} {:>10} {:<30} {:<5} {:>25} {:>10} {:>8} {:>8}",
            "dir",
            "quantity",
            "message",
            "id",
            "signal",
            "order",
            "range",
            "resolution",
            "period",
            "timeout"
        );
        for (input, m) in &self.mappings {
            let id = id_text(m.id);
            let order = match m.byte_order {
                ByteOrder::Intel => "Intel",
                ByteOrder::Motorola => "Moto",
            };
            let resolution = if m.resolution == 0.0 {
                match m.value_kind {
                    ValueKind::Float32 => "float".to_owned(),
                    _ => "double".to_owned(),
                }
            } else {
                format!("{:.6}", m.resolution)
                    .trim_end_matches('0')
                    .trim_end_matches('.')
                    .to_owned()
            };
            let _ = writeln!(
                t,
                "{:<3} {:<26} {:<24} {:>10} {:<30} {:<5} {:>25} {:>10} {:>6}ms {:>8} {}",
                if *input { "in" } else { "out" },
                m.quantity,
                format!("{}{}", m.message, if m.fd { " (FD)" } else { "" }),
                id,
                m.signal,
                order,
                format!("{:.4}..{:.4}", m.range.0, m.range.1),
                resolution,
                millis(m.period),
                m.timeout
                    .map_or("-".to_owned(), |d| format!("{}ms", millis(d))),
                m.unit,
            );
        }
        for m in self.inputs.iter().chain(&self.outputs) {
            if let Some(p) = m.protected() {
                let _ = writeln!(
                    t,
                    "e2e {}: {}, counter modulo {}{}",
                    m.name(),
                    p.protection.profile.name(),
                    p.modulo,
                    p.protection
                        .checksum_byte
                        .map_or(String::new(), |b| format!(", checksum in byte {b}"))
                );
            }
        }
        if !self.restbus.messages.is_empty() {
            let busiest =
                super::restbus::Sender::new(&self.restbus, std::time::Duration::from_millis(1))
                    .busiest_tick();
            let _ = writeln!(
                t,
                "restbus: {} messages for the nodes not at the bench (at 1 ms ticks, the busiest \
                 tick sends {busiest} of their frames)",
                self.restbus.messages.len()
            );
            for m in &self.restbus.messages {
                let _ = writeln!(
                    t,
                    "rest {:<24} {:>10} {:<20} {:>9} {}",
                    m.name,
                    id_text(m.id),
                    format!("{:?}", m.kind),
                    m.period
                        .map_or("-".to_owned(), |p| format!("{}ms", millis(p))),
                    m.protected.map_or(String::new(), |p| format!(
                        "e2e {}",
                        p.protection.profile.name()
                    ))
                );
            }
        }
        if !self.ecu.is_empty() {
            let _ = writeln!(
                t,
                "ecu: {} messages of the ECU{} supervised besides its commands",
                self.ecu.messages.len(),
                self.ecu
                    .node
                    .as_deref()
                    .map_or(String::new(), |n| format!(" (node {n})"))
            );
            for w in &self.ecu.messages {
                let m = &w.map;
                let _ = writeln!(
                    t,
                    "ecu  {:<24} {:>10} {:>9} {:>9} {}",
                    m.name,
                    id_text(m.id),
                    if m.period.is_zero() {
                        "-".to_owned()
                    } else {
                        format!("{}ms", millis(m.period))
                    },
                    w.timeout
                        .map_or("-".to_owned(), |d| format!("{}ms", millis(d))),
                    m.protected.map_or(String::new(), |p| format!(
                        "e2e {}",
                        p.protection.profile.name()
                    ))
                );
            }
        }
        for w in &self.warnings {
            let _ = writeln!(t, "warning: {w}");
        }
        t
    }
}

/// One message's share of the bus ([`BusProfile::loads`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MessageLoad {
    /// Who sends it: `in` (the ECU's command), `out` (the plant's output), `rest` (the
    /// restbus) or `ecu` (the ECU's other messages, `[ecu]`, those with a period).
    pub dir: &'static str,
    /// The message's name in the DBC.
    pub name: String,
    /// Its identifier.
    pub id: CanId,
    /// Data bytes on the wire.
    pub bytes: usize,
    /// `classic`, `FD` or `FD+BRS`.
    pub format: &'static str,
    /// Its frame's bits at worst.
    pub bits: FrameBits,
    /// Time between its frames, s (its period over its multiplexor pages).
    pub interval_s: f64,
    /// The fraction of the bus's time it takes at worst.
    pub load: f64,
}

impl BusProfile {
    /// The worst-case bus load of every message the profile maps at `rate`: the ECU's
    /// commands, then the plant's outputs (each page of a multiplexed message a frame of its own).
    pub fn loads(&self, rate: &Bitrate) -> Vec<MessageLoad> {
        let format = |fd: bool, brs: bool| match (fd, brs) {
            (false, _) => "classic",
            (true, false) => "FD",
            (true, true) => "FD+BRS",
        };
        let load = |dir, name: &str, id: CanId, bytes: usize, fd: (bool, bool), interval_s: f64| {
            let bits = FrameBits::worst_case(bytes, id.is_extended(), fd.0, fd.1);
            MessageLoad {
                dir,
                name: name.to_owned(),
                id,
                bytes,
                format: format(fd.0, fd.1),
                bits,
                interval_s,
                load: message_load(bits, interval_s, rate),
            }
        };
        let mapped = |dir, m: &MessageMap| {
            let interval_s = m.period.as_secs_f64() / m.pages() as f64;
            load(dir, &m.name, m.id, m.frame_len, (m.fd, m.brs), interval_s)
        };
        let rest = self.restbus.messages.iter().filter_map(|m| {
            let period = m.period?.as_secs_f64();
            Some(load("rest", &m.name, m.id, m.data.len(), m.fd, period))
        });
        let ecu = self
            .ecu
            .messages
            .iter()
            .filter(|w| !w.map.period.is_zero())
            .map(|w| mapped("ecu", &w.map));
        self.inputs
            .iter()
            .map(|m| mapped("in", m))
            .chain(self.outputs.iter().map(|m| mapped("out", m)))
            .chain(rest)
            .chain(ecu)
            .collect()
    }

    /// [`BusProfile::loads`] as `bus check --bitrate` prints it: one line per message, the
    /// total, and a warning above [`LOAD_WARNING`].
    pub fn load_report(&self, rate: &Bitrate) -> String {
        use std::fmt::Write;
        let kbit = |bps: f64| format!("{} kbit/s", bps / 1e3);
        let mut t = format!(
            "bus load at {}{}, worst-case bit stuffing (ISO 11898-1 frame lengths):\n",
            kbit(rate.nominal_bps),
            rate.data_bps
                .map_or(String::new(), |d| format!(", FD data phase {}", kbit(d)))
        );
        let _ = writeln!(
            t,
            "{:<4} {:<24} {:>10} {:>5} {:<7} {:>9} {:>6} {:>8}",
            "dir", "message", "id", "bytes", "format", "interval", "bits", "load"
        );
        let loads = self.loads(rate);
        for l in &loads {
            let id = id_text(l.id);
            let _ = writeln!(
                t,
                "{:<4} {:<24} {id:>10} {:>5} {:<7} {:>7}ms {:>6} {:>7.2}%",
                l.dir,
                l.name,
                l.bytes,
                l.format,
                millis(Duration::from_secs_f64(l.interval_s)),
                l.bits.nominal + l.bits.data,
                l.load * 100.0
            );
        }
        let total: f64 = loads.iter().map(|l| l.load).sum();
        let _ = writeln!(t, "total {:.2} %", total * 100.0);
        if total > LOAD_WARNING {
            let _ = writeln!(
                t,
                "warning: the worst-case load {:.1} % is above {:.0} %: arbitration delays the \
                 lower-priority messages",
                total * 100.0,
                LOAD_WARNING * 100.0
            );
        }
        t
    }
}

/// The worst-case load above which `bus check` warns, as a fraction: 70 %, the usual design
/// limit for a CAN bus (above it the lowest-priority messages' response times grow fast).
pub const LOAD_WARNING: f64 = 0.7;

fn decode_by_id<const N: usize>(maps: &[MessageMap], frame: &Frame) -> Option<(usize, Values<N>)> {
    let k = maps.iter().position(|m| m.id() == frame.can_id())?;
    let mut v = Values::<N>::default();
    maps[k].decode(frame, &mut v.0).ok()?;
    Some((k, v))
}

fn read(path: &Path) -> Result<String, ProfileError> {
    let bytes = std::fs::read(path).map_err(|source| ProfileError::Io {
        file: path.display().to_string(),
        source,
    })?;
    Ok(crate::can::dbc::decode_text(&bytes))
}

fn parse_file(file: &str, text: &str) -> Result<File, ProfileError> {
    toml::from_str(text).map_err(|source| ProfileError::Toml {
        file: file.to_owned(),
        source,
    })
}

/// One mapping before messages are assembled.
struct Pending {
    input: bool,
    key: String,
    message: usize,
    binding: Binding,
    info: MappingInfo,
}

struct Builder<'a> {
    file: &'a str,
    db: &'a Database,
    warnings: Vec<String>,
}

fn normalise_unit(u: &str) -> String {
    let u: String = u
        .to_lowercase()
        .chars()
        .filter(|c| !c.is_whitespace() && *c != '^' && *c != '*' && *c != '.')
        .collect();
    // Vector's unit names (Volkswagen databases) and common spellings.
    match u.as_str() {
        "°" | "degree" | "degrees" | "unit_degreofarc" => "deg".into(),
        "°/s" | "degree/s" | "degrees/s" | "dps" | "unit_degreofarcpersecon" => "deg/s".into(),
        "kph" | "kmh" | "km/hr" | "unit_kilometerperhour" => "km/h".into(),
        "m/s²" | "m/ss" | "mps2" | "unit_meterperseconsquar" => "m/s2".into(),
        "nm" => "nm".into(),
        _ => u,
    }
}

impl<'a> Builder<'a> {
    fn new(file: &'a str, db: &'a Database) -> Self {
        Self {
            file,
            db,
            warnings: Vec::new(),
        }
    }

    fn err(&self, key: &str, reason: impl Into<String>) -> ProfileError {
        ProfileError::Key {
            file: self.file.to_owned(),
            key: key.to_owned(),
            reason: reason.into(),
        }
    }

    fn message(&self, key: &str, name: &str) -> Result<(usize, &'a MessageDef), ProfileError> {
        let db = self.db;
        db.messages()
            .iter()
            .enumerate()
            .find(|(_, m)| m.name() == name)
            .ok_or_else(|| self.err(key, format!("the DBC has no message {name}")))
    }

    fn signal_of(&self, key: &str, m: &MessageDef, name: &str) -> Result<usize, ProfileError> {
        m.signal_index(name)
            .map_err(|e| self.err(key, e.to_string()))
    }

    /// A quantity's table, or list of tables.
    fn mappings(&self, key: &str, value: &toml::Value) -> Result<Vec<Mapping>, ProfileError> {
        let one = |v: &toml::Value| {
            Mapping::deserialize(v.clone()).map_err(|e| self.err(key, e.message().to_owned()))
        };
        match value {
            toml::Value::Array(list) => list.iter().map(one).collect(),
            v => one(v).map(|m| vec![m]),
        }
    }

    fn period(&self, f: &File, m: &MessageDef) -> Result<Duration, ProfileError> {
        let key = format!("messages.\"{}\".period_s", m.name());
        match f.messages.get(m.name()).and_then(|x| x.period_s) {
            Some(p) if p.is_finite() && (1e-4..=10.0).contains(&p) => {
                Ok(Duration::from_secs_f64(p))
            }
            Some(p) => Err(self.err(&key, format!("{p} s is outside [0.0001, 10] s"))),
            None => m.cycle_time().ok_or_else(|| {
                self.err(
                    &key,
                    format!(
                        "message {} has no GenMsgCycleTime in the DBC; give its period here",
                        m.name()
                    ),
                )
            }),
        }
    }

    fn mapping(
        &mut self,
        input: bool,
        key: String,
        (slot, name, unit, kind, range): (usize, &'static str, &'static str, Kind, (f64, f64)),
        m: &Mapping,
    ) -> Result<Pending, ProfileError> {
        let skey = format!("{key}.signal");
        let (msg_name, sig_name) = m
            .signal
            .split_once('.')
            .ok_or_else(|| self.err(&skey, "expected MESSAGE.SIGNAL"))?;
        let (message, def) = self.message(&skey, msg_name)?;
        let signal = self.signal_of(&skey, def, sig_name)?;
        let sig = &def.signals()[signal];
        let layout = sig.layout();
        if !(m.factor.is_finite() && m.factor != 0.0 && m.offset.is_finite()) {
            return Err(self.err(
                &format!("{key}.factor"),
                format!("({}, {}) is not a usable map", m.factor, m.offset),
            ));
        }
        let page = match sig.multiplexed() {
            None => None,
            Some(c) if def.signals()[c.switch].multiplexed().is_none() => Some(c.ranges[0].0),
            Some(_) => {
                return Err(self.err(
                    &skey,
                    "signals behind a multiplexed multiplexor (extended multiplexing) cannot \
                     be mapped; map a signal of the first level",
                ));
            }
        };
        let profile_map = Affine {
            factor: m.factor,
            offset: m.offset,
        };
        // Inputs: plant = f * signal + o. Outputs: signal = f * plant + o.
        let (from_signal, to_signal) = if input {
            (profile_map, profile_map.inverse())
        } else {
            (profile_map.inverse(), profile_map)
        };
        // What the signal can carry (its DBC range, within what the bits hold), in the
        // quantity's unit.
        let sign = match &m.sign {
            None => None,
            Some(name) => {
                let key = format!("{key}.sign");
                let k = self.signal_of(&key, def, name)?;
                let l = def.signals()[k].layout();
                if l.bits() != 1 || l.is_float() || k == signal {
                    return Err(self.err(&key, format!("{name} must be another 1-bit signal")));
                }
                Some(l)
            }
        };
        let (raw_lo, raw_hi) = layout.raw_span();
        let (mut lo, mut hi) = layout
            .range()
            .map_or((raw_lo, raw_hi), |(a, b)| (a.max(raw_lo), b.min(raw_hi)));
        if sign.is_some() {
            // The magnitude's range, mirrored.
            hi = lo.abs().max(hi.abs());
            lo = -hi;
        }
        let (a, b) = (from_signal.apply(lo), from_signal.apply(hi));
        let carried = (a.min(b), a.max(b));
        let resolution = if layout.is_float() {
            0.0
        } else {
            (layout.factor() * from_signal.factor).abs()
        };
        if kind != Kind::Wrapping && (carried.0 > range.0 || carried.1 < range.1) {
            self.warnings.push(format!(
                "{key}: {}.{} carries {:.6}..{:.6} {unit}, which clips the quantity's range {}..{} {unit}",
                def.name(),
                sig.name(),
                carried.0,
                carried.1,
                range.0,
                range.1
            ));
        }
        if normalise_unit(sig.unit()) != normalise_unit(unit)
            && !(unit.is_empty() && sig.unit().is_empty())
        {
            self.warnings.push(format!(
                "{key}: {}.{} is in \"{}\" but {name} is in \"{unit}\" (a stand-in signal? check factor and offset)",
                def.name(),
                sig.name(),
                sig.unit()
            ));
        }
        let timeout = match m.timeout_s {
            None => None,
            Some(_) if !input => {
                return Err(self.err(
                    &format!("{key}.timeout_s"),
                    "only inputs are supervised for timeouts",
                ));
            }
            Some(t) if t.is_finite() && (1e-3..=60.0).contains(&t) => {
                Some(Duration::from_secs_f64(t))
            }
            Some(t) => {
                return Err(self.err(
                    &format!("{key}.timeout_s"),
                    format!("{t} s is outside [0.001, 60] s"),
                ));
            }
        };
        Ok(Pending {
            input,
            key,
            message,
            binding: Binding {
                signal,
                quantity: slot,
                layout,
                from_signal,
                to_signal,
                kind,
                page,
                sign,
            },
            info: MappingInfo {
                quantity: name,
                unit,
                message: def.name().to_owned(),
                id: def.id(),
                fd: def.is_fd(),
                signal: sig.name().to_owned(),
                signal_unit: sig.unit().to_owned(),
                byte_order: layout.byte_order(),
                value_kind: layout.kind(),
                range: carried,
                resolution,
                period: Duration::ZERO,
                timeout,
            },
        })
    }

    fn protection(&self, f: &File, def: &MessageDef) -> Result<Option<Protected>, ProfileError> {
        let Some(e) = f.e2e.get(def.name()) else {
            return Ok(None);
        };
        let key = format!("e2e.\"{}\"", def.name());
        let counter_name = e.counter.as_deref().ok_or_else(|| {
            self.err(
                &format!("{key}.counter"),
                "a protected message needs its counter signal",
            )
        })?;
        let counter =
            def.signals()[self.signal_of(&format!("{key}.counter"), def, counter_name)?].layout();
        if counter.is_float() || counter.bits() > 32 {
            return Err(self.err(
                &format!("{key}.counter"),
                format!("{counter_name} must be an integer signal of at most 32 bits"),
            ));
        }
        let checksum_byte = if e.profile == Profile::None {
            None
        } else {
            let name = e.checksum.as_deref().ok_or_else(|| {
                self.err(
                    &format!("{key}.checksum"),
                    format!("profile {} needs the checksum signal", e.profile.name()),
                )
            })?;
            let l = def.signals()[self.signal_of(&format!("{key}.checksum"), def, name)?].layout();
            let (a, b) = l.byte_span();
            if l.bits() != 8 || b - a != 1 || l.is_float() {
                return Err(self.err(
                    &format!("{key}.checksum"),
                    format!("{name} must be one whole byte (8 bits on a byte boundary)"),
                ));
            }
            Some(a)
        };
        let mut data_ids = [0u8; 16];
        match (&e.data_ids, e.profile) {
            (Some(ids), Profile::AutosarP2) if ids.len() == 16 => data_ids.copy_from_slice(ids),
            (Some(ids), Profile::AutosarP2) => {
                return Err(self.err(
                    &format!("{key}.data_ids"),
                    format!(
                        "autosar_p2 needs 16 DataIDs, one per counter value; got {}",
                        ids.len()
                    ),
                ));
            }
            (None, Profile::AutosarP2) => {
                return Err(self.err(
                    &format!("{key}.data_ids"),
                    "autosar_p2 needs its 16 DataIDs",
                ));
            }
            (Some(_), _) => {
                return Err(self.err(&format!("{key}.data_ids"), "only autosar_p2 uses data_ids"));
            }
            (None, _) => {}
        }
        let protection = Protection {
            profile: e.profile,
            checksum_byte,
            data_id: e.data_id,
            data_ids,
        };
        let modulo = protection.counter_modulo(counter.bits());
        let max_delta = match e.max_delta_counter {
            None => 1,
            Some(d) if d >= 1 && (d as u64) < modulo => d as u64,
            Some(d) => {
                return Err(self.err(
                    &format!("{key}.max_delta_counter"),
                    format!(
                        "{d} is outside [1, {}]: the counter {counter_name} takes {modulo} \
                         values, and a step of 0 is a repeat",
                        modulo.saturating_sub(1)
                    ),
                ));
            }
        };
        Ok(Some(Protected {
            protection,
            counter,
            modulo,
            max_delta,
        }))
    }

    fn assemble(
        &self,
        f: &File,
        pending: &[Pending],
        input: bool,
    ) -> Result<Vec<MessageMap>, ProfileError> {
        let mut order: Vec<usize> = pending
            .iter()
            .filter(|p| p.input == input)
            .map(|p| p.message)
            .collect();
        order.sort_by_key(|&k| self.db.messages()[k].id());
        order.dedup();
        let mut maps = Vec::with_capacity(order.len());
        for k in order {
            let def = &self.db.messages()[k];
            let bindings: Vec<Binding> = pending
                .iter()
                .filter(|p| p.input == input && p.message == k)
                .map(|p| p.binding)
                .collect();
            for (i, b) in bindings.iter().enumerate() {
                if let Some(other) = bindings[..i].iter().find(|o| o.signal == b.signal) {
                    let name = |b: &Binding| {
                        if input {
                            Input::ALL[b.quantity].name()
                        } else {
                            Output::ALL[b.quantity].name()
                        }
                    };
                    return Err(self.err(
                        &format!("{}s.{}", if input { "input" } else { "output" }, name(b)),
                        format!(
                            "{}.{} is already mapped to {}",
                            def.name(),
                            def.signals()[b.signal].name(),
                            name(other)
                        ),
                    ));
                }
            }
            let protected = self.protection(f, def)?;
            self.check_layout(f, def, pending, input, k, protected.as_ref())?;
            let mut template = [0u8; FD_MAX_LEN];
            let signs: Vec<_> = bindings.iter().filter_map(|b| b.sign).collect();
            for (i, s) in def.signals().iter().enumerate() {
                if bindings.iter().any(|b| b.signal == i)
                    || s.is_multiplexor()
                    || signs.contains(&s.layout())
                {
                    continue;
                }
                if let Some(raw) = s.start_raw() {
                    let l = s.layout();
                    let bits = if l.is_float() {
                        if l.bits() == 32 {
                            u64::from((raw as f32).to_bits())
                        } else {
                            raw.to_bits()
                        }
                    } else {
                        raw as i64 as u64
                    };
                    l.put_bits(&mut template[..def.frame_len()], bits);
                }
            }
            let mut pages: Vec<u64> = bindings.iter().filter_map(|b| b.page).collect();
            pages.sort_unstable();
            pages.dedup();
            let switch = bindings
                .iter()
                .find_map(|b| def.signals()[b.signal].multiplexed())
                .map(|c| def.signals()[c.switch].layout());
            maps.push(MessageMap {
                name: def.name().to_owned(),
                id: def.id(),
                frame_len: def.frame_len(),
                fd: def.is_fd(),
                brs: def.bitrate_switch(),
                period: self.period(f, def)?,
                bindings,
                template,
                protected,
                switch,
                pages,
            });
        }
        Ok(maps)
    }

    /// Refuses mappings that cannot work on message `def` (index `k`): a counter that overlaps
    /// the checksum, a quantity on the counter's or the checksum's bits (the plant would write
    /// both), and a published multiplexor (its pages would never be sent).
    fn check_layout(
        &self,
        f: &File,
        def: &MessageDef,
        pending: &[Pending],
        input: bool,
        k: usize,
        protected: Option<&Protected>,
    ) -> Result<(), ProfileError> {
        let len = def.frame_len();
        let ours = || {
            pending
                .iter()
                .filter(|p| p.input == input && p.message == k)
        };
        for p in ours() {
            let sig = &def.signals()[p.binding.signal];
            if !input && sig.is_multiplexor() {
                return Err(self.err(
                    &p.key,
                    format!(
                        "{}.{} is the multiplexor of {}: the plant sets it to the page of each \
                         frame it sends, so it cannot carry a quantity",
                        def.name(),
                        sig.name(),
                        def.name()
                    ),
                ));
            }
        }
        let Some(prot) = protected else {
            return Ok(());
        };
        let key = format!("e2e.\"{}\"", def.name());
        let counter = bit_mask(&prot.counter, len);
        let checksum = prot.protection.checksum_byte.map(|b| {
            let mut m = [0u8; FD_MAX_LEN];
            m[b] = 0xFF;
            m
        });
        let overlaps =
            |a: &[u8; FD_MAX_LEN], b: &[u8; FD_MAX_LEN]| a.iter().zip(b).any(|(x, y)| x & y != 0);
        if let Some(c) = &checksum
            && overlaps(&counter, c)
        {
            return Err(self.err(
                &format!("{key}.counter"),
                format!(
                    "{} overlaps the checksum {} (byte {}): the checksum would overwrite it",
                    f.e2e[def.name()].counter.as_deref().unwrap_or_default(),
                    f.e2e[def.name()].checksum.as_deref().unwrap_or_default(),
                    prot.protection.checksum_byte.unwrap_or_default()
                ),
            ));
        }
        for p in ours() {
            let data = bit_mask(&p.binding.layout, len);
            let on = if overlaps(&data, &counter) {
                Some("counter")
            } else if checksum.as_ref().is_some_and(|c| overlaps(&data, c)) {
                Some("checksum")
            } else {
                None
            };
            if let Some(what) = on {
                return Err(self.err(
                    &p.key,
                    format!(
                        "{}.{} shares bits with the {what} of {key}: one would overwrite the \
                         other",
                        def.name(),
                        def.signals()[p.binding.signal].name()
                    ),
                ));
            }
        }
        Ok(())
    }

    fn build(mut self, f: File, dbc_file: &str) -> Result<BusProfile, ProfileError> {
        let restbus_spec = f.restbus.clone();
        let mut pending = Vec::new();
        for (name, maps) in &f.inputs {
            let q = Input::from_name(name).ok_or_else(|| {
                self.err(
                    &format!("inputs.{name}"),
                    format!(
                        "no such input; the inputs are {}",
                        Input::ALL
                            .iter()
                            .map(|q| q.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })?;
            let maps = self.mappings(&format!("inputs.{name}"), maps)?;
            if maps.len() != 1 {
                return Err(self.err(
                    &format!("inputs.{name}"),
                    format!(
                        "an input comes from exactly one signal; {} given",
                        maps.len()
                    ),
                ));
            }
            let spec = (q.index(), q.name(), q.unit(), q.kind(), q.range());
            pending.push(self.mapping(true, format!("inputs.{name}"), spec, &maps[0])?);
        }
        for (name, maps) in f.outputs.iter() {
            let q = Output::from_name(name).ok_or_else(|| {
                self.err(
                    &format!("outputs.{name}"),
                    format!(
                        "no such output; the outputs are {}",
                        Output::ALL
                            .iter()
                            .map(|q| q.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })?;
            let maps = self.mappings(&format!("outputs.{name}"), maps)?;
            for (i, m) in maps.iter().enumerate() {
                let key = if i == 0 {
                    format!("outputs.{name}")
                } else {
                    format!("outputs.{name}[{i}]")
                };
                let spec = (q.index(), q.name(), q.unit(), q.kind(), q.range());
                pending.push(self.mapping(false, key, spec, m)?);
            }
        }
        // A message is read or published, never both.
        for p in pending.iter().filter(|p| p.input) {
            if let Some(o) = pending.iter().find(|o| !o.input && o.message == p.message) {
                return Err(self.err(
                    &o.key,
                    format!(
                        "message {} carries inputs ({}) and outputs; the plant either reads a \
                         message or publishes it",
                        p.info.message, p.key
                    ),
                ));
            }
        }
        // The rest of the vehicle: every message the plant does not map, as `[restbus]` says.
        let mapped: Vec<CanId> = pending.iter().map(|p| p.info.id).collect();
        let mut restbus = match &restbus_spec {
            None => Schedule::default(),
            Some(spec) => Schedule::plan(self.db, spec, &mapped)
                .map_err(|e| self.err(&format!("restbus.{}", e.key), e.reason))?,
        };
        // A restbus message's counter and checksum, from its `[e2e]` entry.
        for planned in &mut restbus.messages {
            let (_, def) = self.message(&format!("restbus: {}", planned.name), &planned.name)?;
            planned.protected = self.protection(&f, def)?;
        }
        // The ECU's own messages, supervised though the plant reads no signal of them.
        let ecu = match &f.ecu {
            None => EcuMessages::default(),
            Some(spec) => {
                let names = |input: bool| -> Vec<&str> {
                    pending
                        .iter()
                        .filter(|p| p.input == input)
                        .map(|p| p.info.message.as_str())
                        .collect()
                };
                let rest: Vec<&str> = restbus.messages.iter().map(|m| m.name.as_str()).collect();
                self.ecu_messages(&f, spec, &names(true), &names(false), &rest)?
            }
        };
        for name in f.e2e.keys() {
            let restbus_sends = restbus.messages.iter().any(|m| &m.name == name);
            let ecu_sends = ecu.messages.iter().any(|m| &m.map.name == name);
            if !restbus_sends && !ecu_sends && !pending.iter().any(|p| &p.info.message == name) {
                self.message(&format!("e2e.\"{name}\""), name)?;
                return Err(self.err(
                    &format!("e2e.\"{name}\""),
                    format!(
                        "no quantity is mapped in message {name}, the restbus does not send it \
                         and [ecu] does not supervise it"
                    ),
                ));
            }
        }
        for name in f.messages.keys() {
            self.message(&format!("messages.\"{name}\""), name)?;
        }
        let steering_ratio = match f.steering_ratio {
            None => DEFAULT_STEERING_RATIO,
            Some(r) if r.is_finite() && (1.0..=100.0).contains(&r) => r,
            Some(r) => return Err(self.err("steering_ratio", format!("{r} is outside [1, 100]"))),
        };
        let inputs = self.assemble(&f, &pending, true)?;
        let outputs = self.assemble(&f, &pending, false)?;
        if pending.is_empty() {
            self.warnings.push(
                "the profile maps no quantity: the plant would read and send nothing".to_owned(),
            );
        }
        for m in inputs.iter().chain(&outputs) {
            let ms = m.period.as_secs_f64() * 1e3;
            if (ms - ms.round()).abs() > 1e-6 {
                self.warnings.push(format!(
                    "messages.\"{}\" period {ms} ms is not a whole number of milliseconds: a \
                     plant stepping at 1 ms (hil-config/plant.toml) schedules it every {} ms",
                    m.name,
                    ms.round().max(1.0)
                ));
            }
        }
        for p in pending.iter().filter(|p| p.input) {
            let period = inputs
                .iter()
                .find(|m| m.name == p.info.message)
                .map_or(Duration::ZERO, |m| m.period);
            if let Some(t) = p.info.timeout.filter(|&t| t < 2 * period) {
                return Err(self.err(
                    &format!("{}.timeout_s", p.key),
                    format!(
                        "{} s is shorter than two periods of {} ({} s)",
                        t.as_secs_f64(),
                        p.info.message,
                        period.as_secs_f64()
                    ),
                ));
            }
        }
        let mut input_timeouts = [None; Input::COUNT];
        let mut mappings = Vec::with_capacity(pending.len());
        for p in pending {
            let maps = if p.input { &inputs } else { &outputs };
            let period = maps
                .iter()
                .find(|m| m.name == p.info.message)
                .map_or(Duration::ZERO, |m| m.period);
            if p.input {
                input_timeouts[p.binding.quantity] = p.info.timeout;
            }
            mappings.push((p.input, MappingInfo { period, ..p.info }));
        }
        Ok(BusProfile {
            file: self.file.to_owned(),
            dbc_file: dbc_file.to_owned(),
            db: self.db.clone(),
            inputs,
            outputs,
            input_timeouts,
            steering_ratio,
            mappings,
            warnings: self.warnings,
            restbus,
            ecu,
        })
    }

    /// A message's period if it has one: the profile's `[messages."X"] period_s`, else the DBC's
    /// `GenMsgCycleTime`.
    fn optional_period(&self, f: &File, m: &MessageDef) -> Result<Option<Duration>, ProfileError> {
        let given = f.messages.get(m.name()).and_then(|x| x.period_s).is_some();
        if given || m.cycle_time().is_some() {
            self.period(f, m).map(Some)
        } else {
            Ok(None)
        }
    }

    /// `[ecu]`: the ECU's messages the plant supervises, with their codecs, timeouts and the
    /// schedule a sender of them plays.
    fn ecu_messages(
        &self,
        f: &File,
        spec: &EcuSpec,
        inputs: &[&str],
        outputs: &[&str],
        restbus: &[&str],
    ) -> Result<EcuMessages, ProfileError> {
        let key_err = |e: ecu_messages::EcuError| self.err(&format!("ecu.{}", e.key), e.reason);
        let chosen =
            ecu_messages::select(self.db, spec, inputs, outputs, restbus).map_err(key_err)?;
        let mut messages = Vec::with_capacity(chosen.len());
        let mut sending = RestbusSpec::default();
        for k in chosen {
            let def = &self.db.messages()[k];
            let period = self.optional_period(f, def)?;
            let timeout = ecu_messages::timeout(spec, def, period).map_err(key_err)?;
            let protected = self.protection(f, def)?;
            sending.messages.push(def.name().to_owned());
            let send = match (def.send().kind, period) {
                (Some(_), _) => None,
                (None, Some(_)) => Some(SendOverride::Cyclic),
                (None, None) => Some(SendOverride::OnEvent),
            };
            sending.message.insert(
                def.name().to_owned(),
                MessageOverride {
                    period_s: period.map(|p| p.as_secs_f64()),
                    send,
                    start_delay_s: None,
                },
            );
            messages.push(Watched {
                map: MessageMap {
                    name: def.name().to_owned(),
                    id: def.id(),
                    frame_len: def.frame_len(),
                    fd: def.is_fd(),
                    brs: def.bitrate_switch(),
                    period: period.unwrap_or(Duration::ZERO),
                    bindings: Vec::new(),
                    template: [0u8; FD_MAX_LEN],
                    protected,
                    switch: None,
                    pages: Vec::new(),
                },
                timeout,
            });
        }
        let mut schedule = if messages.is_empty() {
            Schedule::default()
        } else {
            Schedule::plan(self.db, &sending, &[])
                .map_err(|e| self.err("ecu", format!("as a sender plays them: {e}")))?
        };
        for planned in &mut schedule.messages {
            planned.protected = messages
                .iter()
                .find(|m| m.map.name == planned.name)
                .and_then(|m| m.map.protected);
        }
        Ok(EcuMessages {
            node: spec.node.clone(),
            messages,
            schedule,
        })
    }
}

/// An identifier as `bus check` prints it: `0x123`, or `0x18DAF110x` for a 29-bit one.
fn id_text(id: CanId) -> String {
    if id.is_extended() {
        format!("0x{:08X}x", id.raw())
    } else {
        format!("0x{:03X}", id.raw())
    }
}

/// A duration in milliseconds, as short as it is exact to the microsecond (2, 1.5, 0.1).
fn millis(d: Duration) -> String {
    let us = d.as_micros();
    if us.is_multiple_of(1000) {
        (us / 1000).to_string()
    } else {
        format!("{:.3}", us as f64 / 1e3)
            .trim_end_matches('0')
            .to_owned()
    }
}

/// The bits `layout` takes in a frame of `len` bytes, as a byte mask.
fn bit_mask(layout: &SignalLayout, len: usize) -> [u8; FD_MAX_LEN] {
    let mut m = [0u8; FD_MAX_LEN];
    let ones = if layout.bits() >= 64 {
        u64::MAX
    } else {
        (1u64 << layout.bits()) - 1
    };
    layout.put_bits(&mut m[..len], ones);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    const DBC: &str = "VERSION \"\"\nNS_ :\nBS_:\nBU_: A\n\
        BO_ 256 CMD: 8 A\n SG_ Angle : 0|16@1- (0.01,0) [-40|40] \"deg\" A\n \
        SG_ Counter : 48|4@1+ (1,0) [0|15] \"\" A\n SG_ Crc : 56|8@1+ (1,0) [0|255] \"\" A\n\n\
        BO_ 512 OUT: 8 A\n SG_ Roll : 7|16@0- (0.01,0) [-90|90] \"deg\" A\n \
        SG_ Spare : 16|8@1+ (1,0) [0|255] \"\" A\n\n\
        BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 10000;\nBA_DEF_ SG_ \"GenSigStartValue\" INT 0 1000;\n\
        BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\nBA_DEF_DEF_ \"GenSigStartValue\" 0;\n\
        BA_ \"GenMsgCycleTime\" BO_ 256 10;\nBA_ \"GenSigStartValue\" SG_ 512 Spare 42;\n";

    fn profile(toml: &str) -> Result<BusProfile, ProfileError> {
        BusProfile::from_parts("p.toml", &format!("dbc = \"x.dbc\"\n{toml}"), "x.dbc", DBC)
    }

    const GOOD: &str = "[inputs.road_wheel_angle_deg]\nsignal = \"CMD.Angle\"\ntimeout_s = 0.05\n\
        [outputs.roll_angle_deg]\nsignal = \"OUT.Roll\"\n\
        [e2e.CMD]\nprofile = \"crc8_sae_j1850\"\ncounter = \"Counter\"\nchecksum = \"Crc\"\n\
        [messages.OUT]\nperiod_s = 0.002\n";

    #[test]
    fn a_good_profile_maps_both_ways() {
        let p = profile(GOOD).unwrap();
        assert_eq!(p.inputs().len(), 1);
        assert_eq!(p.outputs().len(), 1);
        assert_eq!(p.outputs()[0].period(), Duration::from_millis(2));
        assert_eq!(p.inputs()[0].period(), Duration::from_millis(10));
        assert_eq!(
            p.input_timeout(Input::RoadWheelAngle),
            Some(Duration::from_millis(50))
        );
        let mut v = [f64::NAN; Output::COUNT];
        v[Output::RollAngle.index()] = -1.5;
        let f = p.outputs()[0].encode(&v, 0, 0);
        // Motorola -150 = 0xFF6A in bytes 0-1; the unmapped Spare has its start value 42.
        assert_eq!(&f.data()[..3], &[0xFF, 0x6A, 42]);
        let mut back = [f64::NAN; Output::COUNT];
        p.outputs()[0].decode(&f, &mut back).unwrap();
        assert_eq!(back[Output::RollAngle.index()], -1.5);
    }

    #[test]
    fn errors_name_the_key() {
        let cases = [
            (
                "[inputs.road_wheel_angle_deg]\nsignal = \"CMD.Nope\"\n",
                "inputs.road_wheel_angle_deg.signal",
                "has no signal Nope",
            ),
            (
                "[inputs.road_wheel_angle_deg]\nsignal = \"NOPE.Angle\"\n",
                "inputs.road_wheel_angle_deg.signal",
                "no message NOPE",
            ),
            (
                "[inputs.steering]\nsignal = \"CMD.Angle\"\n",
                "inputs.steering",
                "no such input",
            ),
            (
                "[outputs.roll_angle_deg]\nsignal = \"OUT.Roll\"\n",
                "messages.\"OUT\".period_s",
                "no GenMsgCycleTime",
            ),
            (
                "[inputs.road_wheel_angle_deg]\nsignal = \"CMD.Angle\"\n[e2e.CMD]\nprofile = \"crc8_sae_j1850\"\ncounter = \"Counter\"\n",
                "e2e.\"CMD\".checksum",
                "needs the checksum",
            ),
            (
                "[inputs.road_wheel_angle_deg]\nsignal = \"CMD.Angle\"\n[e2e.CMD]\nprofile = \"crc8_sae_j1850\"\ncounter = \"Counter\"\nchecksum = \"Crc\"\nmax_delta_counter = 16\n",
                "e2e.\"CMD\".max_delta_counter",
                "16 is outside [1, 15]",
            ),
            (
                "[inputs.road_wheel_angle_deg]\nsignal = \"CMD.Angle\"\n[e2e.CMD]\nprofile = \"crc8_sae_j1850\"\ncounter = \"Counter\"\nchecksum = \"Crc\"\nmax_delta_counter = 0\n",
                "e2e.\"CMD\".max_delta_counter",
                "0 is outside [1, 15]",
            ),
            (
                "[inputs.road_wheel_angle_deg]\nsignal = \"CMD.Angle\"\n[inputs.bar_torque_front_nm]\nsignal = \"CMD.Angle\"\n",
                "inputs.road_wheel_angle_deg",
                "already mapped",
            ),
            (
                "[inputs.road_wheel_angle_deg]\nsignal = \"CMD.Angle\"\n[e2e.CMD]\nprofile = \"autosar_p2\"\ncounter = \"Counter\"\nchecksum = \"Crc\"\n",
                "e2e.\"CMD\".data_ids",
                "16 DataIDs",
            ),
            (
                "[inputs.road_wheel_angle_deg]\nsignal = \"CMD.Angle\"\nfactor = 0.0\n",
                "inputs.road_wheel_angle_deg.factor",
                "not a usable map",
            ),
        ];
        for (toml, key, reason) in cases {
            let e = profile(toml).unwrap_err().to_string();
            assert!(
                e.contains(&format!("`{key}`")) && e.contains(reason),
                "{toml}\n=> {e}"
            );
        }
        let e =
            BusProfile::from_parts("p.toml", "dbc = \"x\"\n", "x.dbc", "BO_ broken").unwrap_err();
        assert!(
            e.to_string().starts_with("x.dbc: DBC does not parse"),
            "{e}"
        );
    }

    #[test]
    fn warns_about_clipping_and_units() {
        let p = profile(
            "[outputs.roll_rate_dps]\nsignal = \"OUT.Roll\"\n[messages.OUT]\nperiod_s = 0.01\n",
        )
        .unwrap();
        let w = p.warnings().join("\n");
        assert!(w.contains("clips"), "{w}");
        assert!(
            w.contains("\"deg\" but roll_rate_dps is in \"deg/s\""),
            "{w}"
        );
    }

    #[test]
    fn the_default_profile_loads_clean() {
        let p = BusProfile::embedded().unwrap();
        assert!(p.warnings().is_empty(), "{:?}", p.warnings());
        assert_eq!(p.inputs().len(), 3);
        assert_eq!(p.outputs().len(), 7);
    }
}
