//! Protocol v3 frames of `crates/io/PROTOCOL.md`: one motor-driver board per datagram, each
//! board owning a [`ChannelSet`] (the base: drive, yaw, IMU, drive encoders, legs; or arm
//! joints, one SENSO-Joint board each as in 4.3.3). Fixed layouts per channel set,
//! little-endian, with magic, version, kind, payload length, driver id, flags, the board's
//! command status, channel mask, session epoch, sequence number, timestamp, an optional
//! authentication tag ([`LinkKey`]) and a CRC-32. No allocation.

use crc::{Crc, CRC_32_ISO_HDLC};

use crate::auth::{LinkKey, TAG_LEN};
use crate::messages::{ActuatorCommand, LegCommand, SensorFrame, MAX_ARM};

pub const MAGIC: [u8; 4] = *b"BBOT";
pub const VERSION: u8 = 3;
pub const HEADER_LEN: usize = 40;
/// Flags bit 0: the frame carries an authentication tag before its CRC.
pub const FLAG_TAGGED: u8 = 1;
pub const CRC_LEN: usize = 4;
/// Every sensor payload starts with the board's sample time (f64, s).
pub const SENSOR_TIME_LEN: usize = 8;
/// Base sensors: lean x/y, yaw, three rates, two drive encoders (8 f64), legs (u32), reserved u32.
pub const BASE_SENSOR_LEN: usize = 8 * 8 + 8;
/// One arm joint's sensors: absolute encoder, incremental encoder, torque (3 f64).
pub const JOINT_SENSOR_LEN: usize = 3 * 8;
/// Base command: drive x/y and yaw torques (3 f64), the leg command (u32), reserved u32.
pub const BASE_COMMAND_LEN: usize = 3 * 8 + 8;
/// One arm joint's command: its torque (f64).
pub const JOINT_COMMAND_LEN: usize = 8;
/// Largest datagram either side accepts (anything longer is corrupt).
pub const MAX_DATAGRAM: usize = 1024;

const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// Frame kinds.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Driver -> daemon: one reading of the board's sensors.
    Sensors = 1,
    /// Daemon -> driver: the board's commands for one period.
    Command = 2,
}

/// The channels one driver board owns: bit 0 the base, bit 1 + j arm joint j (left arm first).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ChannelSet(u32);

/// Mask of every valid channel bit.
const ALL_BITS: u32 = (1 << (1 + MAX_ARM)) - 1;

impl ChannelSet {
    pub const EMPTY: ChannelSet = ChannelSet(0);
    pub const BASE: ChannelSet = ChannelSet(1);

    /// Arm joint `j` (0-based, left arm first).
    pub fn joint(j: usize) -> Option<ChannelSet> {
        (j < MAX_ARM).then(|| ChannelSet(1 << (1 + j)))
    }
    /// Joints `0..n`.
    pub fn joints_below(n: usize) -> ChannelSet {
        (0..n.min(MAX_ARM)).filter_map(ChannelSet::joint).fold(ChannelSet::EMPTY, ChannelSet::union)
    }
    pub fn from_bits(bits: u32) -> Option<ChannelSet> {
        (bits & !ALL_BITS == 0).then_some(ChannelSet(bits))
    }
    pub fn bits(self) -> u32 {
        self.0
    }
    pub fn union(self, other: ChannelSet) -> ChannelSet {
        ChannelSet(self.0 | other.0)
    }
    pub fn intersection(self, other: ChannelSet) -> ChannelSet {
        ChannelSet(self.0 & other.0)
    }
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
    pub fn has_base(self) -> bool {
        self.0 & 1 != 0
    }
    /// The arm joints, ascending.
    pub fn joints(self) -> impl Iterator<Item = usize> {
        (0..MAX_ARM).filter(move |j| self.0 & (1 << (1 + j)) != 0)
    }
    pub fn n_joints(self) -> usize {
        (self.0 >> 1).count_ones() as usize
    }
    /// Bytes of this set's sensor payload.
    pub fn sensor_payload(self) -> usize {
        SENSOR_TIME_LEN + if self.has_base() { BASE_SENSOR_LEN } else { 0 } + JOINT_SENSOR_LEN * self.n_joints()
    }
    /// Bytes of this set's command payload.
    pub fn command_payload(self) -> usize {
        (if self.has_base() { BASE_COMMAND_LEN } else { 0 }) + JOINT_COMMAND_LEN * self.n_joints()
    }
    /// Bytes of this set's sensor frame, with a tag when `tagged`.
    pub fn sensor_frame_len(self, tagged: bool) -> usize {
        HEADER_LEN + self.sensor_payload() + if tagged { TAG_LEN } else { 0 } + CRC_LEN
    }
    /// Bytes of this set's command frame, with a tag when `tagged`.
    pub fn command_frame_len(self, tagged: bool) -> usize {
        HEADER_LEN + self.command_payload() + if tagged { TAG_LEN } else { 0 } + CRC_LEN
    }

    /// A channel name of the config: `base`, `left_arm`, `right_arm`, or an arm joint by its
    /// URDF name (`left_j1` .. `left_j7`, `right_j1` ..), for arms of `arm_dof` joints.
    pub fn parse(name: &str, arm_dof: usize) -> Option<ChannelSet> {
        let arm = |side: usize| {
            (0..arm_dof)
                .filter_map(|k| ChannelSet::joint(side * arm_dof + k))
                .fold(ChannelSet::EMPTY, ChannelSet::union)
        };
        match name {
            "base" => Some(ChannelSet::BASE),
            "left_arm" => Some(arm(0)),
            "right_arm" => Some(arm(1)),
            _ => {
                let (side, k) = name
                    .strip_prefix("left_j")
                    .map(|k| (0, k))
                    .or_else(|| name.strip_prefix("right_j").map(|k| (1, k)))?;
                let k: usize = k.parse().ok()?;
                (1..=arm_dof).contains(&k).then(|| ChannelSet::joint(side * arm_dof + k - 1)).flatten()
            }
        }
    }
}

/// Why a datagram was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("length {got}, expected {expected}")]
    Length { got: usize, expected: usize },
    #[error("bad magic")]
    Magic,
    #[error("protocol version {0}, expected 3")]
    Version(u8),
    #[error("flags {0:#x}: unknown bits")]
    Flags(u8),
    #[error("frame kind {0}")]
    Kind(u8),
    #[error("channel mask {0:#x} names no channel set")]
    Channels(u32),
    #[error("CRC mismatch")]
    Crc,
    #[error("no authentication tag, and the link requires one")]
    Untagged,
    #[error("an authentication tag, and the link has no key")]
    Unexpected,
    #[error("authentication tag mismatch")]
    BadTag,
}

impl FrameError {
    /// A failed authentication (an intact frame of another key, or of none), not corruption.
    pub fn is_unauthenticated(self) -> bool {
        matches!(self, FrameError::Untagged | FrameError::Unexpected | FrameError::BadTag)
    }
}

/// What a board's sensor frame says of the daemon's commands (zero in commands).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CommandStatus {
    /// Periods since the board last applied a command of the daemon (0: this period's; 255 and
    /// more read 255).
    pub age: u8,
    /// Commands the board refused in this session of its own (wrapping).
    pub refused: u32,
}

/// The envelope of a frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Header {
    /// The board's id (0..16), from the config.
    pub driver: u8,
    /// The channels the payload carries.
    pub channels: ChannelSet,
    /// The sender's session: new at each start of the sender, so that a restarted sender's
    /// sequence numbers are never read against its last session's.
    pub epoch: u32,
    /// Per sender, driver and session: +1 every frame, never reused.
    pub seq: u64,
    /// The sender's monotonic clock when the frame was made (ns).
    pub stamp_ns: u64,
    /// Sensor frames: the board's view of the daemon's commands.
    pub status: CommandStatus,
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
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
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

fn write_header(w: &mut Writer<'_>, kind: Kind, h: &Header, payload: usize, tagged: bool) {
    w.bytes(&MAGIC);
    w.bytes(&[VERSION, kind as u8]);
    w.bytes(&(payload as u16).to_le_bytes());
    let flags = if tagged { FLAG_TAGGED } else { 0 };
    let age = if kind == Kind::Sensors { h.status.age } else { 0 };
    w.bytes(&[h.driver, flags, age, 0]);
    w.u32(h.channels.bits());
    w.u32(h.epoch);
    w.u32(if kind == Kind::Sensors { h.status.refused } else { 0 });
    w.bytes(&h.seq.to_le_bytes());
    w.bytes(&h.stamp_ns.to_le_bytes());
}

/// Append the tag (with a key) and the CRC to the `body` bytes of header and payload in `buf`;
/// returns the datagram length.
fn seal(buf: &mut [u8], body: usize, key: Option<&LinkKey>) -> usize {
    let mut end = body;
    if let Some(key) = key {
        let tag = key.tag(buf.get(..body).unwrap_or(&[]));
        if let Some(dst) = buf.get_mut(body..body + TAG_LEN) {
            dst.copy_from_slice(&tag);
        }
        end += TAG_LEN;
    }
    let crc = CRC32.checksum(buf.get(..end).unwrap_or(&[]));
    if let Some(dst) = buf.get_mut(end..end + CRC_LEN) {
        dst.copy_from_slice(&crc.to_le_bytes());
    }
    end + CRC_LEN
}

/// An intact, authentic frame: its header and its payload, not yet applied.
pub struct Frame<'a> {
    pub header: Header,
    payload: &'a [u8],
}

/// Check the envelope of a datagram: length, magic, version, kind, flags, channel mask, payload
/// length for that mask, CRC (any failing: corrupt); then, on a link with a key, the tag (on a
/// link without one, a tagged frame is refused: the two sides disagree on the key).
pub fn open<'a>(buf: &'a [u8], kind: Kind, key: Option<&LinkKey>) -> Result<Frame<'a>, FrameError> {
    if buf.len() < HEADER_LEN + CRC_LEN || buf.len() > MAX_DATAGRAM {
        return Err(FrameError::Length { got: buf.len(), expected: HEADER_LEN + CRC_LEN });
    }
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
    let [driver, flags, age, _] = r.take::<4>();
    if flags & !FLAG_TAGGED != 0 {
        return Err(FrameError::Flags(flags));
    }
    let tagged = flags & FLAG_TAGGED != 0;
    let bits = r.u32();
    let channels = ChannelSet::from_bits(bits).filter(|c| !c.is_empty()).ok_or(FrameError::Channels(bits))?;
    let expected_payload = match kind {
        Kind::Sensors => channels.sensor_payload(),
        Kind::Command => channels.command_payload(),
    };
    let body = HEADER_LEN + expected_payload;
    let tag_len = if tagged { TAG_LEN } else { 0 };
    let expected = body + tag_len + CRC_LEN;
    if payload != expected_payload || buf.len() != expected {
        return Err(FrameError::Length { got: buf.len(), expected });
    }
    let sealed = expected - CRC_LEN;
    let crc = buf.get(sealed..expected).and_then(|b| <[u8; 4]>::try_from(b).ok()).map(u32::from_le_bytes);
    if crc != Some(CRC32.checksum(buf.get(..sealed).unwrap_or(&[]))) {
        return Err(FrameError::Crc);
    }
    match (key, tagged) {
        (Some(_), false) => return Err(FrameError::Untagged),
        (None, true) => return Err(FrameError::Unexpected),
        (Some(key), true) if !key.verify(buf.get(..body).unwrap_or(&[]), buf.get(body..sealed).unwrap_or(&[])) => {
            return Err(FrameError::BadTag)
        }
        _ => {}
    }
    let epoch = r.u32();
    let refused = r.u32();
    let seq = r.u64();
    let stamp_ns = r.u64();
    let status = match kind {
        Kind::Sensors => CommandStatus { age, refused },
        Kind::Command => CommandStatus::default(),
    };
    Ok(Frame {
        header: Header { driver, channels, epoch, seq, stamp_ns, status },
        payload: buf.get(HEADER_LEN..body).unwrap_or(&[]),
    })
}

impl Frame<'_> {
    /// Write the channels this sensor frame carries into `f` (the others stay as they are);
    /// returns the board's sample time (s).
    pub fn sensors_into(&self, f: &mut SensorFrame) -> f64 {
        let mut r = Reader { buf: self.payload, at: 0 };
        let t = r.f64();
        if self.header.channels.has_base() {
            f.t = t;
            r.f64s(&mut f.lean);
            f.yaw = r.f64();
            r.f64s(&mut f.rate);
            r.f64s(&mut f.ball_angle);
            f.legs_deployed = r.u32();
            r.u32();
        }
        for j in self.header.channels.joints() {
            let [p, i, tau] = [r.f64(), r.f64(), r.f64()];
            if let (Some(a), Some(b), Some(c)) =
                (f.arm_position.get_mut(j), f.arm_position_incremental.get_mut(j), f.arm_torque.get_mut(j))
            {
                (*a, *b, *c) = (p, i, tau);
            }
        }
        t
    }

    /// Write the channels this command carries into `c` (the others stay as they are).
    pub fn command_into(&self, c: &mut ActuatorCommand) {
        let mut r = Reader { buf: self.payload, at: 0 };
        if self.header.channels.has_base() {
            r.f64s(&mut c.drive);
            c.yaw = r.f64();
            c.legs = match r.u32() {
                1 => LegCommand::Deploy,
                2 => LegCommand::Retract,
                _ => LegCommand::Keep,
            };
            r.u32();
        }
        for j in self.header.channels.joints() {
            let tau = r.f64();
            if let Some(a) = c.arm.get_mut(j) {
                *a = tau;
            }
        }
    }
}

/// Encode the sensor frame of the board and channels of `h` (driver side), tagged with `key`;
/// returns the datagram length.
pub fn encode_sensors(h: &Header, f: &SensorFrame, key: Option<&LinkKey>, buf: &mut [u8; MAX_DATAGRAM]) -> usize {
    let channels = h.channels;
    let mut w = Writer { buf, at: 0 };
    write_header(&mut w, Kind::Sensors, h, channels.sensor_payload(), key.is_some());
    w.f64s(&[f.t]);
    if channels.has_base() {
        w.f64s(&f.lean);
        w.f64s(&[f.yaw]);
        w.f64s(&f.rate);
        w.f64s(&f.ball_angle);
        w.u32(f.legs_deployed);
        w.u32(0);
    }
    for j in channels.joints() {
        let get = |a: &[f64; MAX_ARM]| a.get(j).copied().unwrap_or(0.0);
        w.f64s(&[get(&f.arm_position), get(&f.arm_position_incremental), get(&f.arm_torque)]);
    }
    seal(buf, HEADER_LEN + channels.sensor_payload(), key)
}

/// Encode the command of the board and channels of `h` (daemon side), tagged with `key`;
/// returns the datagram length.
pub fn encode_command(h: &Header, c: &ActuatorCommand, key: Option<&LinkKey>, buf: &mut [u8; MAX_DATAGRAM]) -> usize {
    let channels = h.channels;
    let mut w = Writer { buf, at: 0 };
    write_header(&mut w, Kind::Command, h, channels.command_payload(), key.is_some());
    if channels.has_base() {
        w.f64s(&c.drive);
        w.f64s(&[c.yaw]);
        w.u32(c.legs as u32);
        w.u32(0);
    }
    for j in channels.joints() {
        w.f64s(&[c.arm.get(j).copied().unwrap_or(0.0)]);
    }
    seal(buf, HEADER_LEN + channels.command_payload(), key)
}

/// Decode a sensor frame on its own: its header and the channels it carries (others zero).
pub fn decode_sensors(buf: &[u8], key: Option<&LinkKey>) -> Result<(Header, SensorFrame), FrameError> {
    let frame = open(buf, Kind::Sensors, key)?;
    let mut f = SensorFrame { seq: frame.header.seq, ..SensorFrame::default() };
    f.t = frame.sensors_into(&mut f);
    Ok((frame.header, f))
}

/// Decode a command on its own: its header and the channels it carries (others zero).
pub fn decode_command(buf: &[u8], key: Option<&LinkKey>) -> Result<(Header, ActuatorCommand), FrameError> {
    let frame = open(buf, Kind::Command, key)?;
    let mut c = ActuatorCommand { seq: frame.header.seq, ..ActuatorCommand::default() };
    frame.command_into(&mut c);
    Ok((frame.header, c))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> SensorFrame {
        let mut f = SensorFrame {
            t: 1.25,
            lean: [0.01, -0.02],
            yaw: 0.3,
            rate: [0.1, 0.2, 0.3],
            ball_angle: [4.0, -5.0],
            n_arm: 14,
            legs_deployed: 1,
            ..SensorFrame::default()
        };
        for i in 0..MAX_ARM {
            f.arm_position[i] = i as f64 * 0.1;
            f.arm_position_incremental[i] = i as f64 * 0.11;
            f.arm_torque[i] = -(i as f64);
        }
        f
    }

    fn command() -> ActuatorCommand {
        let mut c = ActuatorCommand {
            seq: 0,
            drive: [1.0, -2.0],
            yaw: 0.5,
            legs: LegCommand::Retract,
            ..ActuatorCommand::default()
        };
        for (i, a) in c.arm.iter_mut().enumerate() {
            *a = 0.25 * i as f64 - 1.0;
        }
        c
    }

    fn set(names: &[&str]) -> ChannelSet {
        names
            .iter()
            .map(|n| ChannelSet::parse(n, 7).unwrap_or_else(|| panic!("{n}")))
            .fold(ChannelSet::EMPTY, ChannelSet::union)
    }

    /// The layouts PROTOCOL.md tabulates: base, one joint, one 7-joint arm.
    fn kinds() -> [ChannelSet; 3] {
        [ChannelSet::BASE, set(&["right_j4"]), set(&["left_arm"])]
    }

    fn key() -> LinkKey {
        LinkKey::from_bytes(*b"ballbot test key")
    }

    fn header(driver: u8, channels: ChannelSet, seq: u64) -> Header {
        Header {
            driver,
            channels,
            epoch: 0xdead_beef,
            seq,
            stamp_ns: 7,
            status: CommandStatus { age: 3, refused: 0x0102_0304 },
        }
    }

    #[test]
    fn channel_names_follow_the_urdf_joints_left_arm_first() {
        assert_eq!(ChannelSet::parse("left_j1", 7), ChannelSet::joint(0));
        assert_eq!(ChannelSet::parse("right_j1", 7), ChannelSet::joint(7));
        assert_eq!(ChannelSet::parse("right_j2", 2), ChannelSet::joint(3));
        assert_eq!(ChannelSet::parse("right_arm", 7).map(|c| c.joints().collect::<Vec<_>>()), Some((7..14).collect()));
        for bad in ["right_j8", "left_j0", "right_j3x", "legs", "", "left_j"] {
            assert_eq!(ChannelSet::parse(bad, 7), None, "{bad}");
        }
        assert_eq!(ChannelSet::parse("right_j3", 2), None, "a 2-DOF arm has two joints");
        assert_eq!(set(&["base", "left_arm", "right_arm"]), ChannelSet::BASE.union(ChannelSet::joints_below(14)));
    }

    #[test]
    fn frame_lengths_match_protocol_md() {
        for tagged in [false, true] {
            let lens: Vec<(usize, usize)> =
                kinds().iter().map(|c| (c.sensor_frame_len(tagged), c.command_frame_len(tagged))).collect();
            let expected = if tagged { [(140, 92), (92, 68), (236, 116)] } else { [(124, 76), (76, 52), (220, 100)] };
            assert_eq!(lens, expected, "tagged {tagged}");
        }
        let doc = include_str!("../PROTOCOL.md");
        for line in [
            "| base | 80 | 124 | 140 | 32 | 76 | 92 |",
            "| one arm joint | 32 | 76 | 92 | 8 | 52 | 68 |",
            "| one 7-joint arm | 176 | 220 | 236 | 56 | 100 | 116 |",
        ] {
            assert!(doc.contains(line), "{line}");
        }
    }

    #[test]
    fn frames_of_every_kind_round_trip_bit_for_bit_carrying_only_their_channels() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let k = key();
        for key in [None, Some(&k)] {
            for (id, channels) in kinds().into_iter().enumerate() {
                let id = id as u8 + 3;
                let h = header(id, channels, 42);
                let n = encode_sensors(&h, &frame(), key, &mut buf);
                assert_eq!(n, channels.sensor_frame_len(key.is_some()));
                let (got, f) = decode_sensors(&buf[..n], key).unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(got, h);
                let full = frame();
                assert_eq!(f.t, full.t);
                assert_eq!(
                    f.lean == full.lean && f.rate == full.rate && f.yaw == full.yaw && f.legs_deployed == 1,
                    channels.has_base()
                );
                for j in 0..MAX_ARM {
                    let mine = channels.joints().any(|k| k == j);
                    let expected = if mine {
                        (full.arm_position[j], full.arm_position_incremental[j], full.arm_torque[j])
                    } else {
                        (0.0, 0.0, 0.0)
                    };
                    assert_eq!(
                        (f.arm_position[j], f.arm_position_incremental[j], f.arm_torque[j]),
                        expected,
                        "joint {j}"
                    );
                }
                let n = encode_command(&header(id, channels, 9), &command(), key, &mut buf);
                assert_eq!(n, channels.command_frame_len(key.is_some()));
                let (got, c) = decode_command(&buf[..n], key).unwrap_or_else(|e| panic!("{e}"));
                let status = CommandStatus::default();
                assert_eq!(got, Header { status, ..header(id, channels, 9) }, "commands carry no status");
                let full = command();
                assert_eq!(c.drive == full.drive && c.yaw == full.yaw && c.legs == full.legs, channels.has_base());
                for j in 0..MAX_ARM {
                    assert_eq!(
                        c.arm[j],
                        if channels.joints().any(|k| k == j) { full.arm[j] } else { 0.0 },
                        "joint {j}"
                    );
                }
            }
        }
    }

    #[test]
    fn every_single_bit_flip_of_every_kind_is_caught_and_a_resealed_one_fails_its_tag() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let k = key();
        for key in [None, Some(&k)] {
            for channels in kinds() {
                for kind in [Kind::Sensors, Kind::Command] {
                    let n = match kind {
                        Kind::Sensors => encode_sensors(&header(1, channels, 1), &frame(), key, &mut buf),
                        Kind::Command => encode_command(&header(1, channels, 1), &command(), key, &mut buf),
                    };
                    assert!(open(&buf[..n], kind, key).is_ok());
                    for bit in 0..n * 8 {
                        let mut b = buf;
                        b[bit / 8] ^= 1 << (bit % 8);
                        assert!(open(&b[..n], kind, key).is_err(), "{channels:?} {kind:?} bit {bit}");
                        if key.is_some() && bit / 8 >= HEADER_LEN && bit / 8 < n - CRC_LEN {
                            // A forger who recomputes the CRC still lacks the key.
                            let body = n - CRC_LEN;
                            let crc = CRC32.checksum(&b[..body]);
                            b[body..n].copy_from_slice(&crc.to_le_bytes());
                            assert_eq!(open(&b[..n], kind, key).err(), Some(FrameError::BadTag), "bit {bit}");
                        }
                    }
                    assert!(matches!(open(&buf[..n - 1], kind, key), Err(FrameError::Length { .. })));
                }
            }
        }
    }

    #[test]
    fn version_2_flags_kind_mask_and_key_errors_are_named() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let k = key();
        let n = encode_sensors(&header(0, ChannelSet::BASE, 1), &frame(), None, &mut buf);
        let reopen = |b: &[u8], kind, key| open(b, kind, key).map(|f| f.header);
        let mut b = buf;
        b[4] = 2;
        assert_eq!(reopen(&b[..n], Kind::Sensors, None), Err(FrameError::Version(2)), "v2 frames are refused");
        assert_eq!(reopen(&buf[..n], Kind::Command, None), Err(FrameError::Kind(1)));
        let mut b = buf;
        b[14] = 0x80;
        assert_eq!(reopen(&b[..n], Kind::Sensors, None), Err(FrameError::Channels(0x0080_0001)));
        let mut b = buf;
        b[9] = 0x02;
        assert_eq!(reopen(&b[..n], Kind::Sensors, None), Err(FrameError::Flags(2)));
        // A v2 base sensor frame (116 bytes) is not even of a v3 length.
        assert!(open(&[0u8; 116], Kind::Sensors, None).is_err());
        assert_eq!(reopen(&buf[..n], Kind::Sensors, Some(&k)), Err(FrameError::Untagged), "an untagged forgery");
        let n = encode_sensors(&header(0, ChannelSet::BASE, 1), &frame(), Some(&k), &mut buf);
        assert_eq!(reopen(&buf[..n], Kind::Sensors, None), Err(FrameError::Unexpected), "the sides disagree");
        let other = LinkKey::from_bytes(*b"another robot's!");
        assert_eq!(reopen(&buf[..n], Kind::Sensors, Some(&other)), Err(FrameError::BadTag), "another key");
        assert!([FrameError::Untagged, FrameError::Unexpected, FrameError::BadTag]
            .iter()
            .all(|e| e.is_unauthenticated()));
        assert!(!FrameError::Crc.is_unauthenticated());
    }
}
