//! candump log files: `(1700000000.000100) vcan0 200#F6D704E200000000`, one frame a line, as
//! `candump -l` writes them and can-utils, cantools and python-can read them.
//!
//! Only what the plant's [`Frame`] can hold is read: classic data frames with 3-digit (11-bit)
//! identifiers. Extended and error frames (8-digit identifiers), remote frames (`#R`), CAN FD
//! (`##`) are reported as errors naming the line, never skipped in silence; a caller that wants
//! to skip them can, since each line is its own result. The optional direction field that
//! `candump -x` and python-can's writer append (` R` or ` T`) is kept. Blank lines are skipped.
//!
//! Writing formats text, so it belongs off the real-time thread (hand it frames over a channel).

use std::fmt;
use std::io::{self, BufRead, Write};

use super::frame::Frame;

/// Which way a frame went on the logging interface (`candump -x`, python-can).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Received (`R`).
    Received,
    /// Transmitted (`T`).
    Transmitted,
}

/// One line of a candump log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogRecord {
    /// Time since the Unix epoch (or any epoch the writer used), ns. Logs carry microseconds.
    pub timestamp_ns: u64,
    /// Interface name, e.g. `vcan0`.
    pub interface: String,
    /// The frame.
    pub frame: Frame,
    /// The direction field, if the line has one.
    pub direction: Option<Direction>,
}

/// What is wrong with a line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LineError {
    /// The line does not start with `(seconds.fraction)`.
    #[error("expected a timestamp like (1700000000.000100)")]
    BadTimestamp,
    /// No interface name after the timestamp.
    #[error("expected an interface name after the timestamp")]
    MissingInterface,
    /// No `ID#DATA` after the interface.
    #[error("expected ID#DATA after the interface name")]
    MissingFrame,
    /// The identifier is not 3 hex digits up to 7FF.
    #[error("identifier {0:?} is not 3 hex digits up to 7FF")]
    BadId(String),
    /// An 8-digit identifier: an extended or an error frame.
    #[error("identifier {0:?} is an extended or error frame; only 11-bit frames are supported")]
    ExtendedId(String),
    /// `ID#R`: a remote frame.
    #[error("remote frames are not supported")]
    RemoteFrame,
    /// `ID##...`: a CAN FD frame.
    #[error("CAN FD frames are not supported")]
    FdFrame,
    /// The data is not pairs of hex digits, or is longer than 8 bytes.
    #[error("data {0:?} is not 0 to 8 bytes of hex digit pairs")]
    BadData(String),
    /// Text after the frame other than one direction field.
    #[error("unexpected text after the frame: {0:?}")]
    Trailing(String),
}

/// A log that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CandumpError {
    /// A line did not parse.
    #[error("candump log line {line}: {error}")]
    Line {
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        error: LineError,
    },
    /// Reading failed.
    #[error("candump log: {0}")]
    Io(#[from] io::Error),
}

fn parse_timestamp(token: &str) -> Option<u64> {
    let inner = token.strip_prefix('(')?.strip_suffix(')')?;
    let (secs, frac) = inner.split_once('.')?;
    let all_digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !all_digits(secs) || !all_digits(frac) || frac.len() > 9 {
        return None;
    }
    let secs: u64 = secs.parse().ok()?;
    let frac_ns: u64 = frac.parse::<u64>().ok()? * 10u64.pow(9 - frac.len() as u32);
    secs.checked_mul(1_000_000_000)?.checked_add(frac_ns)
}

fn parse_frame(token: &str) -> Result<Frame, LineError> {
    let (id, data) = token.split_once('#').ok_or(LineError::MissingFrame)?;
    if data.starts_with('#') {
        return Err(LineError::FdFrame);
    }
    if data.starts_with(['R', 'r']) {
        return Err(LineError::RemoteFrame);
    }
    let hex = |s: &str| s.bytes().all(|b| b.is_ascii_hexdigit());
    if id.len() == 8 && hex(id) {
        return Err(LineError::ExtendedId(id.to_owned()));
    }
    let bad_id = || LineError::BadId(id.to_owned());
    if id.len() != 3 || !hex(id) {
        return Err(bad_id());
    }
    let id = u32::from_str_radix(id, 16).map_err(|_| bad_id())?;
    let bad_data = || LineError::BadData(data.to_owned());
    if data.len() % 2 != 0 || data.len() > 16 || !hex(data) {
        return Err(bad_data());
    }
    let mut bytes = [0u8; 8];
    for (i, pair) in data.as_bytes().chunks(2).enumerate() {
        let pair = std::str::from_utf8(pair).map_err(|_| bad_data())?;
        bytes[i] = u8::from_str_radix(pair, 16).map_err(|_| bad_data())?;
    }
    Frame::new(id, &bytes[..data.len() / 2]).map_err(|_| bad_id())
}

/// Parses one non-blank line.
pub fn parse_line(line: &str) -> Result<LogRecord, LineError> {
    let mut tokens = line.split_ascii_whitespace();
    let timestamp_ns = tokens
        .next()
        .and_then(parse_timestamp)
        .ok_or(LineError::BadTimestamp)?;
    let interface = tokens.next().ok_or(LineError::MissingInterface)?.to_owned();
    let frame = parse_frame(tokens.next().ok_or(LineError::MissingFrame)?)?;
    let direction = match tokens.next() {
        None => None,
        Some("R" | "r") => Some(Direction::Received),
        Some("T" | "t") => Some(Direction::Transmitted),
        Some(other) => return Err(LineError::Trailing(other.to_owned())),
    };
    let rest: Vec<&str> = tokens.collect();
    if !rest.is_empty() {
        return Err(LineError::Trailing(rest.join(" ")));
    }
    Ok(LogRecord {
        timestamp_ns,
        interface,
        frame,
        direction,
    })
}

/// One line as candump writes it: microseconds (truncated), interface, `ID#DATA`, direction.
struct Line<'a> {
    timestamp_ns: u64,
    interface: &'a str,
    frame: &'a Frame,
    direction: Option<Direction>,
}

impl fmt::Display for Line<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let us = self.timestamp_ns / 1_000;
        write!(
            f,
            "({}.{:06}) {} {}",
            us / 1_000_000,
            us % 1_000_000,
            self.interface,
            self.frame
        )?;
        match self.direction {
            None => Ok(()),
            Some(Direction::Received) => f.write_str(" R"),
            Some(Direction::Transmitted) => f.write_str(" T"),
        }
    }
}

impl LogRecord {
    /// The record as one log line, without the newline.
    pub fn to_line(&self) -> String {
        Line {
            timestamp_ns: self.timestamp_ns,
            interface: &self.interface,
            frame: &self.frame,
            direction: self.direction,
        }
        .to_string()
    }
}

/// Reads a candump log line by line.
#[derive(Debug)]
pub struct CandumpReader<R> {
    input: R,
    line: usize,
    buf: String,
}

impl<R: BufRead> CandumpReader<R> {
    /// Reads from `input`.
    pub fn new(input: R) -> Self {
        Self {
            input,
            line: 0,
            buf: String::new(),
        }
    }
}

impl<R: BufRead> Iterator for CandumpReader<R> {
    type Item = Result<LogRecord, CandumpError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            self.buf.clear();
            match self.input.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(_) => self.line += 1,
                Err(e) => return Some(Err(e.into())),
            }
            if self.buf.trim().is_empty() {
                continue;
            }
            let line = self.line;
            return Some(parse_line(&self.buf).map_err(|error| CandumpError::Line { line, error }));
        }
    }
}

/// Reads a whole log; the first bad line is the error.
pub fn read_log(input: impl BufRead) -> Result<Vec<LogRecord>, CandumpError> {
    CandumpReader::new(input).collect()
}

/// Writes a candump log.
#[derive(Debug)]
pub struct CandumpWriter<W> {
    out: W,
}

impl<W: Write> CandumpWriter<W> {
    /// Writes to `out` (wrap a file in a `BufWriter`).
    pub fn new(out: W) -> Self {
        Self { out }
    }

    /// Writes one frame.
    pub fn write(&mut self, timestamp_ns: u64, interface: &str, frame: &Frame) -> io::Result<()> {
        let line = Line {
            timestamp_ns,
            interface,
            frame,
            direction: None,
        };
        writeln!(self.out, "{line}")
    }

    /// Writes one record, with its direction field if it has one.
    pub fn write_record(&mut self, record: &LogRecord) -> io::Result<()> {
        let line = Line {
            timestamp_ns: record.timestamp_ns,
            interface: &record.interface,
            frame: &record.frame,
            direction: record.direction,
        };
        writeln!(self.out, "{line}")
    }

    /// Flushes and returns the output.
    pub fn into_inner(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_reference_line() {
        let r = parse_line("(1700000000.000100) vcan0 200#F6D704E200000000").unwrap();
        assert_eq!(r.timestamp_ns, 1_700_000_000_000_100_000);
        assert_eq!(r.interface, "vcan0");
        assert_eq!(r.frame.id(), 0x200);
        assert_eq!(r.frame.data(), &[0xF6, 0xD7, 0x04, 0xE2, 0, 0, 0, 0]);
        let empty = parse_line("(0.5) can1 7FF#").unwrap();
        assert_eq!(empty.timestamp_ns, 500_000_000);
        assert_eq!(empty.frame.len(), 0);
        assert_eq!(parse_line("(1.000001) c 1a2#ab").unwrap().frame.id(), 0x1A2);
    }

    #[test]
    fn write_then_read_round_trips() {
        let frames = [
            (
                1_700_000_000_000_100_000u64,
                Frame::new(0x200, &[0xF6, 0xD7]).unwrap(),
            ),
            (1_700_000_000_001_100_999, Frame::new(0x001, &[]).unwrap()),
            (5, Frame::new(0x7FF, &[0xFF; 8]).unwrap()),
        ];
        let mut w = CandumpWriter::new(Vec::new());
        for (t, f) in &frames {
            w.write(*t, "vcan0", f).unwrap();
        }
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(
            text.lines().next().unwrap(),
            "(1700000000.000100) vcan0 200#F6D7"
        );
        assert_eq!(
            text.lines().nth(2).unwrap(),
            "(0.000000) vcan0 7FF#FFFFFFFFFFFFFFFF"
        );
        let back = read_log(text.as_bytes()).unwrap();
        assert_eq!(back.len(), 3);
        for (((t, f), r), line) in frames.iter().zip(&back).zip(text.lines()) {
            assert_eq!(r.frame, *f);
            assert_eq!(r.timestamp_ns, t / 1000 * 1000);
            assert_eq!(r.to_line(), line);
        }
    }

    #[test]
    fn direction_field_round_trips() {
        let r = parse_line("(1.000002) vcan0 100#01 T").unwrap();
        assert_eq!(r.direction, Some(Direction::Transmitted));
        assert_eq!(r.to_line(), "(1.000002) vcan0 100#01 T");
        let mut w = CandumpWriter::new(Vec::new());
        w.write_record(&r).unwrap();
        assert_eq!(w.into_inner().unwrap(), b"(1.000002) vcan0 100#01 T\n");
    }

    #[test]
    fn errors_name_the_line() {
        let text = "(1.000000) vcan0 100#00\n\n(2.000000) vcan0 100#0\n";
        let mut reader = CandumpReader::new(text.as_bytes());
        assert!(reader.next().unwrap().is_ok());
        let err = reader.next().unwrap().unwrap_err();
        assert_eq!(
            err.to_string(),
            "candump log line 3: data \"0\" is not 0 to 8 bytes of hex digit pairs"
        );
        assert!(reader.next().is_none());
    }

    #[test]
    fn unsupported_forms_are_errors() {
        let cases = [
            ("vcan0 100#00", LineError::BadTimestamp),
            ("(1.x) vcan0 100#00", LineError::BadTimestamp),
            ("(1.0)", LineError::MissingInterface),
            ("(1.0) vcan0", LineError::MissingFrame),
            (
                "(1.0) vcan0 10000000#00",
                LineError::ExtendedId("10000000".into()),
            ),
            ("(1.0) vcan0 800#00", LineError::BadId("800".into())),
            ("(1.0) vcan0 12#00", LineError::BadId("12".into())),
            ("(1.0) vcan0 100#R", LineError::RemoteFrame),
            ("(1.0) vcan0 100##1AA", LineError::FdFrame),
            (
                "(1.0) vcan0 100#001122334455667788",
                LineError::BadData("001122334455667788".into()),
            ),
            ("(1.0) vcan0 100#zz", LineError::BadData("zz".into())),
            ("(1.0) vcan0 100#00 X", LineError::Trailing("X".into())),
            ("(1.0) vcan0 100#00 R x", LineError::Trailing("x".into())),
            (
                "(99999999999999999999.0) vcan0 100#00",
                LineError::BadTimestamp,
            ),
        ];
        for (line, expected) in cases {
            assert_eq!(parse_line(line), Err(expected), "{line}");
        }
    }
}
