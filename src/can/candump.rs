//! candump log files: `(1700000000.000100) vcan0 200#F6D704E200000000`, one frame a line, as
//! `candump -l` writes them and can-utils (canplayer, log2asc), cantools and python-can read them.
//!
//! Data frames of every kind are read and written: a standard ID is 3 hex digits (`123#...`), an
//! extended one 8 (`18DAF110#...`; the width decides, so `00000123` is extended ID 0x123), and a
//! CAN FD frame is `ID##<flags><data>` with one hex flag nibble (BRS 1, ESI 2, FDF 4, as in
//! `canfd_frame.flags`) and 0-64 data bytes of a length a DLC code gives (0-8, 12, 16, 20, 24,
//! 32, 48, 64). Only the bit-rate switch is kept: the error state indicator and the FDF bit (set
//! by newer kernels, so newer candumps write `##5`) are accepted and dropped, since [`Frame`] has
//! no field for them; we write `##0` or `##1`, which python-can (it reads the nibble as a decimal
//! digit) and cantools read. Error frames (an 8-digit ID with CAN_ERR_FLAG, 0x20000000), remote
//! frames (`#R`) and the len8 DLC suffix (`#..._E`) are reported as errors naming the line, never
//! skipped in silence; a caller that wants to skip them can, since each line is its own result.
//! The optional direction field that `candump -x` and python-can's writer append (` R` or ` T`)
//! is kept. Blank lines are skipped.
//!
//! Why not `socketcan::dump` (socketcan 4.0.0), which reads the same grammar: its `Reader` has
//! one error, `InvalidCanFrame`, for every problem with the frame field (ID width or range, odd
//! or non-hex data, too many bytes, bad FD flags) and reports no line number or offending text, so
//! it cannot give the per-line errors below; it pads a CAN FD payload of a length no DLC code
//! gives (9 bytes, say) with zeros to the next valid length instead of rejecting the line; it
//! splits fields on single spaces, so a tab or a double space fails and text after the direction
//! field is ignored rather than reported; and a blank line is an error. Its grammar otherwise
//! agrees with ours (tests/candump_tools.rs reads our logs with it, and pins each difference above).
//!
//! Writing formats text, so it belongs off the real-time thread (hand it frames over a channel).

use std::fmt;
use std::io::{self, BufRead, Read, Write};

use super::frame::{CLASSIC_MAX_LEN, CanId, FD_LENGTHS, FD_MAX_LEN, Frame, MAX_EXTENDED_ID};

/// `CAN_ERR_FLAG` (linux/can.h): an error frame, not a data frame.
const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// The FD flag nibble's bits (linux/can.h): bit-rate switch, error state indicator, FD frame.
const CANFD_BRS: u8 = 0x1;
const CANFD_KNOWN_FLAGS: u8 = 0x1 | 0x2 | 0x4;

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
pub struct CandumpLine {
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
    /// The identifier is neither 3 hex digits up to 7FF nor 8 up to 1FFFFFFF.
    #[error(
        "identifier {0:?} is neither 3 hex digits up to 7FF (standard) nor 8 hex digits up to 1FFFFFFF (extended)"
    )]
    BadId(String),
    /// An 8-digit identifier with CAN_ERR_FLAG (0x20000000): an error frame.
    #[error(
        "identifier {0:?} has CAN_ERR_FLAG (0x20000000): an error frame, not a data frame; error frames are not supported"
    )]
    ErrorFrame(String),
    /// `ID#R`: a remote frame.
    #[error("remote frames are not supported")]
    RemoteFrame,
    /// A classic frame's data is not 0 to 8 pairs of hex digits.
    #[error("data {0:?} is not 0 to 8 bytes of hex digit pairs")]
    BadData(String),
    /// `ID#DATA_D`: a classic frame with a raw DLC above 8 (len8_dlc).
    #[error("data {0:?} has a len8 DLC suffix (_D), which is not supported")]
    Len8Dlc(String),
    /// `ID##...` without a hex flag nibble, or with the undefined bit 8 set.
    #[error("CAN FD frame {0:?} needs one hex flag nibble after ## (BRS 1, ESI 2, FDF 4)")]
    BadFdFlags(String),
    /// A CAN FD frame's data is not 0 to 64 pairs of hex digits.
    #[error("CAN FD data {0:?} is not 0 to 64 bytes of hex digit pairs")]
    BadFdData(String),
    /// A CAN FD frame of a length no DLC code gives.
    #[error("a CAN FD frame cannot have {0} data bytes (0-8, 12, 16, 20, 24, 32, 48 or 64)")]
    BadFdLength(usize),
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
    /// A line is longer than any candump line can be (no newline in `max` bytes).
    #[error(
        "candump log line {line}: longer than {max} bytes without a line break (not a candump log?)"
    )]
    LineTooLong {
        /// 1-based line number.
        line: usize,
        /// The longest line read, bytes.
        max: usize,
    },
    /// Reading failed.
    #[error("candump log: {0}")]
    Io(#[from] io::Error),
}

/// The longest line a reader takes, bytes: a CAN FD frame of 64 bytes with a timestamp, an
/// interface name and a direction is under 200.
pub const MAX_LINE_BYTES: usize = 4096;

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

fn is_hex(s: &str) -> bool {
    s.bytes().all(|b| b.is_ascii_hexdigit())
}

fn parse_id(id: &str) -> Result<CanId, LineError> {
    let bad_id = || LineError::BadId(id.to_owned());
    if !is_hex(id) {
        return Err(bad_id());
    }
    match id.len() {
        3 => u16::from_str_radix(id, 16)
            .ok()
            .and_then(CanId::standard)
            .ok_or_else(bad_id),
        8 => {
            let raw = u32::from_str_radix(id, 16).map_err(|_| bad_id())?;
            if raw & CAN_ERR_FLAG != 0 {
                return Err(LineError::ErrorFrame(id.to_owned()));
            }
            if raw > MAX_EXTENDED_ID {
                return Err(bad_id());
            }
            CanId::extended(raw).ok_or_else(bad_id)
        }
        _ => Err(bad_id()),
    }
}

/// Hex digit pairs into `out`; `None` if they are not pairs of hex digits or do not fit.
fn parse_hex<'a>(data: &str, out: &'a mut [u8; FD_MAX_LEN], max: usize) -> Option<&'a [u8]> {
    if !data.len().is_multiple_of(2) || data.len() / 2 > max || !is_hex(data) {
        return None;
    }
    for (i, pair) in data.as_bytes().chunks(2).enumerate() {
        out[i] = u8::from_str_radix(std::str::from_utf8(pair).ok()?, 16).ok()?;
    }
    Some(&out[..data.len() / 2])
}

fn parse_frame(token: &str) -> Result<Frame, LineError> {
    let (id, data) = token.split_once('#').ok_or(LineError::MissingFrame)?;
    // The frame kind first, so that `00000123#R` says "remote" rather than anything about its ID.
    if let Some(fd) = data.strip_prefix('#') {
        let id = parse_id(id)?;
        let bad_flags = || LineError::BadFdFlags(token.to_owned());
        let flags = fd
            .get(..1)
            .and_then(|f| u8::from_str_radix(f, 16).ok())
            .filter(|f| f & !CANFD_KNOWN_FLAGS == 0)
            .ok_or_else(bad_flags)?;
        let hex = &fd[1..];
        let mut bytes = [0u8; FD_MAX_LEN];
        let bytes = parse_hex(hex, &mut bytes, FD_MAX_LEN)
            .ok_or_else(|| LineError::BadFdData(hex.to_owned()))?;
        if !FD_LENGTHS.contains(&bytes.len()) {
            return Err(LineError::BadFdLength(bytes.len()));
        }
        return Frame::fd(id, bytes, flags & CANFD_BRS != 0)
            .map_err(|_| LineError::BadFdLength(bytes.len()));
    }
    if data.starts_with(['R', 'r']) {
        return Err(LineError::RemoteFrame);
    }
    let id = parse_id(id)?;
    if let Some((payload, dlc)) = data.split_once('_')
        && dlc.len() == 1
        && is_hex(dlc)
        && payload.len() == 2 * CLASSIC_MAX_LEN
    {
        return Err(LineError::Len8Dlc(data.to_owned()));
    }
    let mut bytes = [0u8; FD_MAX_LEN];
    let bytes = parse_hex(data, &mut bytes, CLASSIC_MAX_LEN)
        .ok_or_else(|| LineError::BadData(data.to_owned()))?;
    Frame::classic(id, bytes).map_err(|_| LineError::BadData(data.to_owned()))
}

/// Parses one non-blank line.
pub fn parse_line(line: &str) -> Result<CandumpLine, LineError> {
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
    Ok(CandumpLine {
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

impl CandumpLine {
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

    /// The 1-based line number of the last line read (blank lines count): after a record, its
    /// line in the file.
    pub fn line(&self) -> usize {
        self.line
    }
}

impl<R: BufRead> Iterator for CandumpReader<R> {
    type Item = Result<CandumpLine, CandumpError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            self.buf.clear();
            let mut bounded = (&mut self.input).take(MAX_LINE_BYTES as u64 + 1);
            match bounded.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(n) => {
                    self.line += 1;
                    if n > MAX_LINE_BYTES && !self.buf.ends_with('\n') {
                        let line = self.line;
                        return Some(Err(CandumpError::LineTooLong {
                            line,
                            max: MAX_LINE_BYTES,
                        }));
                    }
                }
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
pub fn read_log(input: impl BufRead) -> Result<Vec<CandumpLine>, CandumpError> {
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
    pub fn write_record(&mut self, record: &CandumpLine) -> io::Result<()> {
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

    fn ext(raw: u32) -> CanId {
        CanId::extended(raw).unwrap()
    }

    fn std_id(raw: u16) -> CanId {
        CanId::standard(raw).unwrap()
    }

    #[test]
    fn reads_extended_and_fd_lines() {
        let fd64: Vec<u8> = (0..64).collect();
        let fd64_hex: String = fd64.iter().map(|b| format!("{b:02X}")).collect();
        let cases = [
            (
                "(1.000000) can0 18DAF110#0102".to_owned(),
                Frame::classic(ext(0x18DA_F110), &[1, 2]).unwrap(),
            ),
            // The width decides: 8 digits are extended whatever the value.
            (
                "(1.000000) can0 00000123#".to_owned(),
                Frame::classic(ext(0x123), &[]).unwrap(),
            ),
            (
                "(1.000000) can0 1FFFFFFF#1122334455667788".to_owned(),
                Frame::classic(
                    ext(0x1FFF_FFFF),
                    &[0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88],
                )
                .unwrap(),
            ),
            (
                format!("(1.000000) can0 123##1{fd64_hex}"),
                Frame::fd(std_id(0x123), &fd64, true).unwrap(),
            ),
            (
                "(1.000000) can0 7FF##0".to_owned(),
                Frame::fd(std_id(0x7FF), &[], false).unwrap(),
            ),
            (
                format!("(1.000000) can0 18DAF110##0{}", "AB".repeat(12)),
                Frame::fd(ext(0x18DA_F110), &[0xAB; 12], false).unwrap(),
            ),
        ];
        for (line, frame) in &cases {
            let r = parse_line(line).unwrap_or_else(|e| panic!("{line}: {e}"));
            assert_eq!(r.frame, *frame, "{line}");
            assert_eq!(r.to_line(), *line, "round trip");
        }
        // ESI (2) and FDF (4, newer kernels) are read and dropped; BRS is kept.
        for (flags, brs) in [
            ("2", false),
            ("3", true),
            ("4", false),
            ("5", true),
            ("7", true),
        ] {
            let line = format!("(1.000000) can0 123##{flags}0102");
            let r = parse_line(&line).unwrap();
            assert_eq!(
                r.frame,
                Frame::fd(std_id(0x123), &[1, 2], brs).unwrap(),
                "{line}"
            );
        }
        // Lowercase hex, as a hand-written log may have it.
        assert_eq!(
            parse_line("(1.000000) can0 18daf110##1ab").unwrap().frame,
            Frame::fd(ext(0x18DA_F110), &[0xAB], true).unwrap()
        );
        // Direction field after an FD frame, as python-can writes it.
        let r = parse_line(&format!("(1.000000) can0 123##1{fd64_hex} R")).unwrap();
        assert_eq!(r.direction, Some(Direction::Received));
    }

    #[test]
    fn writes_extended_and_fd_frames_as_candump_does() {
        let mut w = CandumpWriter::new(Vec::new());
        let frames = [
            Frame::classic(ext(0x18DA_F110), &[0xDE, 0xAD]).unwrap(),
            Frame::fd(std_id(0x3A), &[0x55; 64], true).unwrap(),
            Frame::fd(ext(0x1), &[0; 48], false).unwrap(),
        ];
        for f in &frames {
            w.write(1_700_000_000_123_456_789, "vcan0", f).unwrap();
        }
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "(1700000000.123456) vcan0 18DAF110#DEAD");
        assert_eq!(
            lines[1],
            format!("(1700000000.123456) vcan0 03A##1{}", "55".repeat(64))
        );
        assert_eq!(
            lines[2],
            format!("(1700000000.123456) vcan0 00000001##0{}", "00".repeat(48))
        );
        let back: Vec<Frame> = read_log(text.as_bytes())
            .unwrap()
            .into_iter()
            .map(|r| r.frame)
            .collect();
        assert_eq!(back, frames);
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
            ("(1.0) vcan0 10000", LineError::MissingFrame),
            (
                "(1.0) vcan0 20000004#000C000000000000",
                LineError::ErrorFrame("20000004".into()),
            ),
            (
                "(1.0) vcan0 200000A8##0000C0000",
                LineError::ErrorFrame("200000A8".into()),
            ),
            ("(1.0) vcan0 800#00", LineError::BadId("800".into())),
            ("(1.0) vcan0 12#00", LineError::BadId("12".into())),
            ("(1.0) vcan0 0123#00", LineError::BadId("0123".into())),
            (
                "(1.0) vcan0 123456789#00",
                LineError::BadId("123456789".into()),
            ),
            // CAN_EFF_FLAG / CAN_RTR_FLAG bits are not part of an ID.
            (
                "(1.0) vcan0 80000123#00",
                LineError::BadId("80000123".into()),
            ),
            (
                "(1.0) vcan0 40000123#00",
                LineError::BadId("40000123".into()),
            ),
            ("(1.0) vcan0 1G3#00", LineError::BadId("1G3".into())),
            ("(1.0) vcan0 100#R", LineError::RemoteFrame),
            ("(1.0) vcan0 00000100#R8", LineError::RemoteFrame),
            (
                "(1.0) vcan0 100#001122334455667788",
                LineError::BadData("001122334455667788".into()),
            ),
            ("(1.0) vcan0 100#zz", LineError::BadData("zz".into())),
            (
                "(1.0) vcan0 100#1122334455667788_E",
                LineError::Len8Dlc("1122334455667788_E".into()),
            ),
            ("(1.0) vcan0 100##", LineError::BadFdFlags("100##".into())),
            (
                "(1.0) vcan0 100##G00",
                LineError::BadFdFlags("100##G00".into()),
            ),
            (
                "(1.0) vcan0 100##800",
                LineError::BadFdFlags("100##800".into()),
            ),
            ("(1.0) vcan0 100##10", LineError::BadFdData("0".into())),
            ("(1.0) vcan0 100##1R", LineError::BadFdData("R".into())),
            (
                "(1.0) vcan0 100##1001122334455667788",
                LineError::BadFdLength(9),
            ),
            ("(1.0) vcan0 800##100", LineError::BadId("800".into())),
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
        let too_long = format!("(1.0) vcan0 100##1{}", "00".repeat(65));
        assert_eq!(
            parse_line(&too_long),
            Err(LineError::BadFdData("00".repeat(65)))
        );
        let odd_fd = format!("(1.0) vcan0 100##1{}", "00".repeat(63));
        assert_eq!(parse_line(&odd_fd), Err(LineError::BadFdLength(63)));
    }

    proptest::proptest! {
        #[test]
        fn every_frame_round_trips(
            extended in proptest::bool::ANY,
            raw in 0u32..=0x1FFF_FFFF,
            len in proptest::sample::select(FD_LENGTHS.to_vec()),
            fill in proptest::num::u8::ANY,
            fd in proptest::bool::ANY,
            brs in proptest::bool::ANY,
            t in 0u64..=u64::MAX / 2,
        ) {
            let id = if extended { ext(raw) } else { std_id((raw & 0x7FF) as u16) };
            let data: Vec<u8> = (0..len).map(|i| fill.wrapping_mul(i as u8 + 1)).collect();
            let frame = if fd || len > 8 {
                Frame::fd(id, &data, brs).unwrap()
            } else {
                Frame::classic(id, &data).unwrap()
            };
            let mut w = CandumpWriter::new(Vec::new());
            w.write(t, "can0", &frame).unwrap();
            let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
            let back = parse_line(text.trim_end()).unwrap();
            proptest::prop_assert_eq!(back.frame, frame);
            proptest::prop_assert_eq!(back.timestamp_ns, t / 1000 * 1000);
        }
    }
}
