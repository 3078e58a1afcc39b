//! UDP to the motor drivers (4.3.3), protocol v1 of `crates/io/PROTOCOL.md`: fixed-size
//! little-endian frames with magic, version, kind, length, sequence number, timestamp and a
//! CRC-32. The transport accepts sensor frames only from the configured driver addresses,
//! only intact and only newer than the last accepted one; everything else is counted in
//! [`LinkStats`] and never acted on. No allocation per frame.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use crc::{Crc, CRC_32_ISO_HDLC};

use crate::messages::{ActuatorCommand, LegCommand, SensorFrame, MAX_ARM};
use crate::{LinkStats, Transport, TransportError};

pub const MAGIC: [u8; 4] = *b"BBOT";
pub const VERSION: u8 = 1;
pub const HEADER_LEN: usize = 24;
pub const CRC_LEN: usize = 4;
/// Payload of a sensor frame: 9 + 3 x 14 f64 and two u32.
pub const SENSOR_PAYLOAD: usize = 8 * (9 + 3 * MAX_ARM) + 8;
/// Payload of a command: 3 + 14 f64, the leg command and a reserved u32.
pub const COMMAND_PAYLOAD: usize = 8 * (3 + MAX_ARM) + 8;
pub const SENSOR_FRAME_LEN: usize = HEADER_LEN + SENSOR_PAYLOAD + CRC_LEN;
pub const COMMAND_FRAME_LEN: usize = HEADER_LEN + COMMAND_PAYLOAD + CRC_LEN;
/// Largest datagram either side accepts (anything longer is corrupt).
pub const MAX_DATAGRAM: usize = 1024;

const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// Frame kinds.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Driver -> daemon: one reading of every sensor.
    Sensors = 1,
    /// Daemon -> driver: the commands of one period.
    Command = 2,
}

/// Why a datagram was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("length {got}, expected {expected}")]
    Length { got: usize, expected: usize },
    #[error("bad magic")]
    Magic,
    #[error("protocol version {0}, expected 1")]
    Version(u8),
    #[error("frame kind {0}")]
    Kind(u8),
    #[error("CRC mismatch")]
    Crc,
}

struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        if let Some(dst) = self.buf.get_mut(self.at..self.at + b.len()) {
            dst.copy_from_slice(b);
        }
        self.at += b.len();
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_le_bytes());
        }
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        if let Some(src) = self.buf.get(self.at..self.at + N) {
            out.copy_from_slice(src);
        }
        self.at += N;
        out
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64s(&mut self, out: &mut [f64]) {
        for x in out {
            *x = self.f64();
        }
    }
}

fn header(w: &mut Writer<'_>, kind: Kind, payload: usize, seq: u64, stamp_ns: u64) {
    w.bytes(&MAGIC);
    w.bytes(&[VERSION, kind as u8]);
    w.bytes(&(payload as u16).to_le_bytes());
    w.bytes(&seq.to_le_bytes());
    w.bytes(&stamp_ns.to_le_bytes());
}

fn seal(buf: &mut [u8], len: usize) -> usize {
    let body = len - CRC_LEN;
    let crc = CRC32.checksum(buf.get(..body).unwrap_or(&[]));
    if let Some(dst) = buf.get_mut(body..len) {
        dst.copy_from_slice(&crc.to_le_bytes());
    }
    len
}

/// Check the envelope of a datagram; returns (sequence, timestamp ns) and the payload reader.
fn open(buf: &[u8], kind: Kind, expected: usize) -> Result<(u64, u64, Reader<'_>), FrameError> {
    if buf.len() != expected {
        return Err(FrameError::Length { got: buf.len(), expected });
    }
    let body = expected - CRC_LEN;
    let mut r = Reader { buf, at: 0 };
    if r.take::<4>() != MAGIC {
        return Err(FrameError::Magic);
    }
    let [version, k] = r.take::<2>();
    if version != VERSION {
        return Err(FrameError::Version(version));
    }
    if k != kind as u8 {
        return Err(FrameError::Kind(k));
    }
    let payload = u16::from_le_bytes(r.take()) as usize;
    if payload != expected - HEADER_LEN - CRC_LEN {
        return Err(FrameError::Length { got: payload + HEADER_LEN + CRC_LEN, expected });
    }
    let crc = buf.get(body..expected).and_then(|b| <[u8; 4]>::try_from(b).ok()).map(u32::from_le_bytes);
    if crc != Some(CRC32.checksum(buf.get(..body).unwrap_or(&[]))) {
        return Err(FrameError::Crc);
    }
    let seq = r.u64();
    let stamp = r.u64();
    Ok((seq, stamp, r))
}

/// Encode a sensor frame (driver side) into `buf`; returns the datagram length.
pub fn encode_sensors(f: &SensorFrame, seq: u64, stamp_ns: u64, buf: &mut [u8; MAX_DATAGRAM]) -> usize {
    let mut w = Writer { buf, at: 0 };
    header(&mut w, Kind::Sensors, SENSOR_PAYLOAD, seq, stamp_ns);
    w.f64s(&[f.t]);
    w.f64s(&f.lean);
    w.f64s(&[f.yaw]);
    w.f64s(&f.rate);
    w.f64s(&f.ball_angle);
    w.bytes(&f.n_arm.to_le_bytes());
    w.bytes(&f.legs_deployed.to_le_bytes());
    w.f64s(&f.arm_position);
    w.f64s(&f.arm_position_incremental);
    w.f64s(&f.arm_torque);
    seal(buf, SENSOR_FRAME_LEN)
}

/// Decode a sensor frame; the frame's `seq` is the datagram's sequence number.
pub fn decode_sensors(buf: &[u8]) -> Result<(SensorFrame, u64), FrameError> {
    let (seq, stamp, mut r) = open(buf, Kind::Sensors, SENSOR_FRAME_LEN)?;
    let mut f = SensorFrame { seq, ..SensorFrame::default() };
    f.t = r.f64();
    r.f64s(&mut f.lean);
    f.yaw = r.f64();
    r.f64s(&mut f.rate);
    r.f64s(&mut f.ball_angle);
    f.n_arm = r.u32().min(MAX_ARM as u32);
    f.legs_deployed = r.u32();
    r.f64s(&mut f.arm_position);
    r.f64s(&mut f.arm_position_incremental);
    r.f64s(&mut f.arm_torque);
    Ok((f, stamp))
}

/// Encode a command (daemon side).
pub fn encode_command(c: &ActuatorCommand, seq: u64, stamp_ns: u64, buf: &mut [u8; MAX_DATAGRAM]) -> usize {
    let mut w = Writer { buf, at: 0 };
    header(&mut w, Kind::Command, COMMAND_PAYLOAD, seq, stamp_ns);
    w.f64s(&c.drive);
    w.f64s(&[c.yaw]);
    w.f64s(&c.arm);
    w.bytes(&(c.legs as u32).to_le_bytes());
    w.bytes(&0u32.to_le_bytes());
    seal(buf, COMMAND_FRAME_LEN)
}

/// Decode a command; returns it with its sequence number.
pub fn decode_command(buf: &[u8]) -> Result<(ActuatorCommand, u64), FrameError> {
    let (seq, _stamp, mut r) = open(buf, Kind::Command, COMMAND_FRAME_LEN)?;
    let mut c = ActuatorCommand { seq, ..ActuatorCommand::default() };
    r.f64s(&mut c.drive);
    c.yaw = r.f64();
    r.f64s(&mut c.arm);
    c.legs = match r.u32() {
        1 => LegCommand::Deploy,
        2 => LegCommand::Retract,
        _ => LegCommand::Keep,
    };
    Ok((c, seq))
}

/// Block until `socket` is readable or `timeout` passes (ppoll: nanosecond timeouts, unlike
/// SO_RCVTIMEO's jiffies).
pub fn wait_readable(socket: &UdpSocket, timeout: Duration) {
    use std::os::fd::AsRawFd;
    let mut fd = libc::pollfd { fd: socket.as_raw_fd(), events: libc::POLLIN, revents: 0 };
    let ts = libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: timeout.subsec_nanos() as libc::c_long };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    unsafe { libc::ppoll(&mut fd, 1, &ts, std::ptr::null()) };
}

/// Drivers one transport talks to.
pub const MAX_DRIVERS: usize = 8;

/// The daemon's end of the link.
pub struct UdpTransport {
    socket: UdpSocket,
    drivers: [Option<SocketAddr>; MAX_DRIVERS],
    timeout: Duration,
    period: f64,
    last_seq: Option<u64>,
    seq: u64,
    origin: Instant,
    link: LinkStats,
    buf: [u8; MAX_DATAGRAM],
}

/// Why the link could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum UdpError {
    #[error("cannot bind {addr}: {reason}")]
    Bind { addr: SocketAddr, reason: String },
    #[error("{count} drivers configured; at most 8")]
    TooManyDrivers { count: usize },
    #[error("no driver configured")]
    NoDriver,
}

impl UdpTransport {
    /// Bind `bind`; accept frames from `drivers` only; a read waits at most `timeout`.
    pub fn new(bind: SocketAddr, drivers: &[SocketAddr], timeout: Duration, period: f64) -> Result<UdpTransport, UdpError> {
        if drivers.len() > MAX_DRIVERS {
            return Err(UdpError::TooManyDrivers { count: drivers.len() });
        }
        if drivers.is_empty() {
            return Err(UdpError::NoDriver);
        }
        let socket = UdpSocket::bind(bind).map_err(|e| UdpError::Bind { addr: bind, reason: e.to_string() })?;
        socket.set_nonblocking(true).map_err(|e| UdpError::Bind { addr: bind, reason: e.to_string() })?;
        let mut list = [None; MAX_DRIVERS];
        for (slot, d) in list.iter_mut().zip(drivers) {
            *slot = Some(*d);
        }
        Ok(UdpTransport { socket, drivers: list, timeout, period, last_seq: None, seq: 0, origin: Instant::now(), link: LinkStats::default(), buf: [0; MAX_DATAGRAM] })
    }

    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.socket.local_addr().ok()
    }

    /// Judge one datagram: `Some(frame)` when it is to be acted on.
    fn judge(&mut self, len: usize, from: SocketAddr) -> Option<SensorFrame> {
        if !self.drivers.contains(&Some(from)) {
            self.link.foreign += 1;
            return None;
        }
        match decode_sensors(self.buf.get(..len).unwrap_or(&[])) {
            Err(_) => {
                self.link.corrupt += 1;
                None
            }
            Ok((f, _)) if self.last_seq.is_some_and(|last| f.seq <= last) => {
                self.link.replayed += 1;
                None
            }
            Ok((f, _)) => {
                self.last_seq = Some(f.seq);
                Some(f)
            }
        }
    }
}

impl Transport for UdpTransport {
    /// The newest acceptable frame within the deadline.
    fn read(&mut self) -> Result<SensorFrame, TransportError> {
        let deadline = Instant::now() + self.timeout;
        let mut got = None;
        loop {
            // Everything queued, newest acceptable frame kept.
            loop {
                match self.socket.recv_from(&mut self.buf) {
                    Ok((len, from)) => {
                        if let Some(f) = self.judge(len, from) {
                            got = Some(f);
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(_) => break,
                }
            }
            if got.is_some() {
                break;
            }
            match deadline.checked_duration_since(Instant::now()) {
                Some(left) if !left.is_zero() => wait_readable(&self.socket, left),
                _ => break,
            }
        }
        match got {
            Some(f) => {
                self.link.received += 1;
                Ok(f)
            }
            None => {
                self.link.lost += 1;
                Err(TransportError::Timeout)
            }
        }
    }

    /// The command to every driver (each takes its own joints).
    fn write(&mut self, command: &ActuatorCommand) -> Result<(), TransportError> {
        self.seq += 1;
        let stamp = u64::try_from(self.origin.elapsed().as_nanos()).unwrap_or(u64::MAX);
        let len = encode_command(command, self.seq, stamp, &mut self.buf);
        for d in self.drivers.iter().flatten() {
            // A full socket buffer drops this command: the driver reuses the last one.
            let _ = self.socket.send_to(self.buf.get(..len).unwrap_or(&[]), d);
        }
        Ok(())
    }

    fn period(&self) -> f64 {
        self.period
    }

    fn link(&self) -> LinkStats {
        self.link
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> SensorFrame {
        let mut f = SensorFrame { t: 1.25, lean: [0.01, -0.02], yaw: 0.3, rate: [0.1, 0.2, 0.3], ball_angle: [4.0, -5.0], n_arm: 14, legs_deployed: 1, ..SensorFrame::default() };
        for i in 0..MAX_ARM {
            f.arm_position[i] = i as f64 * 0.1;
            f.arm_position_incremental[i] = i as f64 * 0.11;
            f.arm_torque[i] = -(i as f64);
        }
        f
    }

    #[test]
    fn frame_lengths_match_protocol_md() {
        assert_eq!((SENSOR_PAYLOAD, SENSOR_FRAME_LEN, COMMAND_PAYLOAD, COMMAND_FRAME_LEN), (416, 444, 144, 172));
        let doc = include_str!("../PROTOCOL.md");
        assert!(doc.contains("416 for kind 1, 144 for kind 2") && doc.contains("Sensor frame: 444 bytes. Command frame: 172 bytes."));
    }

    #[test]
    fn frames_round_trip_bit_for_bit() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode_sensors(&frame(), 42, 7, &mut buf);
        assert_eq!(n, SENSOR_FRAME_LEN);
        let (f, stamp) = decode_sensors(&buf[..n]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((f, stamp), (SensorFrame { seq: 42, ..frame() }, 7));
        let c = ActuatorCommand { seq: 0, drive: [1.0, -2.0], yaw: 0.5, arm: [0.25; MAX_ARM], legs: LegCommand::Retract };
        let n = encode_command(&c, 9, 0, &mut buf);
        assert_eq!(decode_command(&buf[..n]).unwrap_or_else(|e| panic!("{e}")), (ActuatorCommand { seq: 9, ..c }, 9));
    }

    #[test]
    fn every_single_bit_flip_is_caught() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode_sensors(&frame(), 1, 0, &mut buf);
        for bit in 0..n * 8 {
            let mut b = buf;
            b[bit / 8] ^= 1 << (bit % 8);
            assert!(decode_sensors(&b[..n]).is_err(), "bit {bit}");
        }
        assert_eq!(decode_sensors(&buf[..n - 1]), Err(FrameError::Length { got: n - 1, expected: n }));
        let mut b = buf;
        b[4] = 2;
        assert_eq!(decode_sensors(&b[..n]), Err(FrameError::Version(2)));
        assert_eq!(decode_command(&buf[..n]).map(|_| ()), Err(FrameError::Length { got: n, expected: COMMAND_FRAME_LEN }));
    }

    #[test]
    fn only_intact_newer_frames_from_a_configured_driver_are_accepted() {
        let driver = UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
        let stranger = UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
        let daddr = driver.local_addr().unwrap_or_else(|e| panic!("{e}"));
        let mut t = UdpTransport::new("127.0.0.1:0".parse().unwrap_or_else(|e| panic!("{e}")), &[daddr], Duration::from_millis(50), 0.002).unwrap_or_else(|e| panic!("{e}"));
        let to = t.local_addr().unwrap_or_else(|| panic!("no address"));
        let mut buf = [0u8; MAX_DATAGRAM];
        let send = |s: &UdpSocket, seq: u64, corrupt: bool| {
            let mut b = buf;
            let n = encode_sensors(&frame(), seq, 0, &mut b);
            if corrupt {
                b[30] ^= 0xff;
            }
            s.send_to(&b[..n], to).unwrap_or_else(|e| panic!("{e}"));
        };
        send(&driver, 5, false);
        assert_eq!(t.read().map(|f| f.seq), Ok(5));
        send(&stranger, 6, false);
        send(&driver, 5, false);
        send(&driver, 7, true);
        assert_eq!(t.read(), Err(TransportError::Timeout));
        assert_eq!(t.link(), LinkStats { received: 1, lost: 1, corrupt: 1, replayed: 1, foreign: 1 });
        send(&driver, 8, false);
        send(&driver, 9, false);
        std::thread::sleep(Duration::from_millis(5));
        assert_eq!(t.read().map(|f| f.seq), Ok(9), "the newest queued frame");
        t.write(&ActuatorCommand::default()).unwrap_or_else(|e| panic!("{e}"));
        driver.set_read_timeout(Some(Duration::from_secs(2))).unwrap_or_else(|e| panic!("{e}"));
        let (n, from) = driver.recv_from(&mut buf).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(from, to);
        assert_eq!(decode_command(&buf[..n]).map(|c| c.1), Ok(1));
    }
}
