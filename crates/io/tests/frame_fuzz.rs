//! Fuzzing the driver protocol (issue 16, item 10): the frame decoder on arbitrary bytes and on
//! mutated valid frames (bit flips, truncations, extensions, overwrites, valid CRCs over
//! garbage, valid tags of a forger holding the key, forged sequence numbers and sessions) never
//! panics and accepts exactly what PROTOCOL.md's layout accepts, with and without the link's
//! key, judged here by an independent reading of that layout; and the UDP transport counts
//! every datagram exactly once (received, corrupt, unauthenticated, replayed, out of window or
//! foreign), on the board it came from. Fixed seeds; `PROPTEST_CASES=N` for a longer run.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use ballbot_io::auth::LinkKey;
use ballbot_io::sequence::{SessionWindow, Verdict};
use ballbot_io::udp::{
    decode_command, decode_sensors, encode_command, encode_sensors, open, ChannelSet, CommandStatus, DriverSpec,
    Header, Kind, MAX_DATAGRAM,
};
use ballbot_io::{ActuatorCommand, LegCommand, LinkStats, SensorFrame, Transport, UdpTransport, MAX_ARM};
use ballbot_testkit::protocol::{authentic, intact, seal, sign, tagged, u32_at, u64_at};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

/// `cases` unless `PROPTEST_CASES` says otherwise; a fixed seed and no persistence files, so
/// that CI runs the same cases every time.
fn config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(cases),
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(seed),
        ..ProptestConfig::default()
    }
}

/// The robot's key of these tests.
const KEY: [u8; 16] = *b"fuzzing link key";

fn link_key(keyed: bool) -> Option<LinkKey> {
    keyed.then_some(LinkKey::from_bytes(KEY))
}

/// The layout's verdict (`ballbot_testkit::protocol`, read from PROTOCOL.md apart from the
/// decoder) on a link with the key or without one.
fn spec_valid(b: &[u8], kind: Kind, keyed: bool) -> bool {
    intact(b, kind as u8) && authentic(b, keyed.then_some(&KEY))
}

/// A channel mask of known channels, not empty.
fn channels() -> impl Strategy<Value = ChannelSet> {
    (1u32..1 << (1 + MAX_ARM)).prop_map(|bits| ChannelSet::from_bits(bits).unwrap_or(ChannelSet::BASE))
}

/// Any f64, NaN, infinities and subnormals included.
fn value() -> impl Strategy<Value = f64> {
    any::<u64>().prop_map(f64::from_bits)
}

fn sensor_values() -> impl Strategy<Value = SensorFrame> {
    (prop::collection::vec(value(), 9 + 3 * MAX_ARM), any::<u32>()).prop_map(|(v, legs)| {
        let mut f = SensorFrame {
            t: v[0],
            lean: [v[1], v[2]],
            yaw: v[3],
            rate: [v[4], v[5], v[6]],
            ball_angle: [v[7], v[8]],
            legs_deployed: legs,
            ..SensorFrame::default()
        };
        for j in 0..MAX_ARM {
            f.arm_position[j] = v[9 + 3 * j];
            f.arm_position_incremental[j] = v[10 + 3 * j];
            f.arm_torque[j] = v[11 + 3 * j];
        }
        f
    })
}

fn command_values() -> impl Strategy<Value = ActuatorCommand> {
    (prop::collection::vec(value(), 3 + MAX_ARM), 0u32..3).prop_map(|(v, legs)| {
        let mut c = ActuatorCommand {
            drive: [v[0], v[1]],
            yaw: v[2],
            legs: [LegCommand::Keep, LegCommand::Deploy, LegCommand::Retract][legs as usize],
            ..ActuatorCommand::default()
        };
        c.arm.copy_from_slice(&v[3..]);
        c
    })
}

/// A valid frame as (kind, bytes).
fn header() -> impl Strategy<Value = Header> {
    (any::<u8>(), channels(), any::<u32>(), any::<u64>(), any::<u64>(), any::<u8>(), any::<u32>()).prop_map(
        |(driver, channels, epoch, seq, stamp_ns, age, refused)| Header {
            driver,
            channels,
            epoch,
            seq,
            stamp_ns,
            status: CommandStatus { age, refused },
        },
    )
}

/// A valid frame as (kind, bytes, tagged with the key).
fn valid_frame() -> impl Strategy<Value = (Kind, Vec<u8>, bool)> {
    (any::<bool>(), any::<bool>(), header(), sensor_values(), command_values()).prop_map(|(sensors, keyed, h, f, c)| {
        let mut buf = [0u8; MAX_DATAGRAM];
        let key = link_key(keyed);
        if sensors {
            let n = encode_sensors(&h, &f, key.as_ref(), &mut buf);
            (Kind::Sensors, buf[..n].to_vec(), keyed)
        } else {
            let n = encode_command(&h, &c, key.as_ref(), &mut buf);
            (Kind::Command, buf[..n].to_vec(), keyed)
        }
    })
}

/// What is done to a valid frame.
#[derive(Clone, Debug)]
enum Mutation {
    /// Flip one to three bits (positions taken modulo the length).
    Flip(Vec<usize>),
    /// Cut the frame to this many bytes (modulo its length).
    Truncate(usize),
    /// Append bytes.
    Extend(Vec<u8>),
    /// Overwrite bytes from an offset (modulo the length).
    Overwrite(usize, Vec<u8>),
    /// A new sequence number (a forged one, up to 2^64 - 1).
    Sequence(u64),
    /// A new value at a header field: magic, version, kind, length, driver id, flags, command
    /// age, reserved, mask, epoch, refused commands.
    Field(usize, u32),
}

/// How a mutated frame is sealed again: not at all, with a valid CRC, or with a valid tag and
/// CRC (a forger who holds the key).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Reseal {
    None,
    Crc,
    Key,
}

fn reseal() -> impl Strategy<Value = Reseal> {
    prop_oneof![Just(Reseal::None), Just(Reseal::Crc), Just(Reseal::Key)]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        prop::collection::vec(any::<usize>(), 1..=3).prop_map(Mutation::Flip),
        any::<usize>().prop_map(Mutation::Truncate),
        prop::collection::vec(any::<u8>(), 1..600).prop_map(Mutation::Extend),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..64)).prop_map(|(at, b)| Mutation::Overwrite(at, b)),
        prop_oneof![Just(u64::MAX), Just(0u64), any::<u64>()].prop_map(Mutation::Sequence),
        (0usize..11, any::<u32>()).prop_map(|(f, v)| Mutation::Field(f, v)),
    ]
}

/// Apply `m` to `b`, then seal it again as `reseal` says over whatever the body became.
fn apply(b: &mut Vec<u8>, m: &Mutation, reseal: Reseal) {
    let n = b.len();
    match m {
        Mutation::Flip(bits) => {
            for bit in bits {
                let bit = bit % (n * 8);
                b[bit / 8] ^= 1 << (bit % 8);
            }
        }
        Mutation::Truncate(k) => b.truncate(k % n),
        Mutation::Extend(extra) => b.extend_from_slice(extra),
        Mutation::Overwrite(at, bytes) => {
            for (i, x) in bytes.iter().enumerate() {
                if let Some(slot) = b.get_mut((at % n) + i) {
                    *slot = *x;
                }
            }
        }
        Mutation::Sequence(seq) => b[24..32].copy_from_slice(&seq.to_le_bytes()),
        Mutation::Field(field, v) => {
            let fields = [(0, 4), (4, 1), (5, 1), (6, 2), (8, 1), (9, 1), (10, 1), (11, 1), (12, 4), (16, 4), (20, 4)];
            let (at, len) = fields[*field];
            b[at..at + len].copy_from_slice(&v.to_le_bytes()[..len]);
        }
    }
    match reseal {
        Reseal::None => {}
        Reseal::Crc => seal(b),
        Reseal::Key => sign(b, &KEY),
    }
}

/// An opened frame carries what its bytes say, at PROTOCOL.md's offsets.
fn check_accepted(b: &[u8], kind: Kind, keyed: bool) -> Result<(), TestCaseError> {
    let f64_at = |at: usize| u64_at(b, at);
    let key = link_key(keyed);
    let trailer = if tagged(b) { 16 + 4 } else { 4 };
    let envelope = |h: &Header| (h.driver, h.channels.bits(), h.epoch, h.seq, h.stamp_ns);
    let fields = (b[8], u32_at(b, 12), u32_at(b, 16), u64_at(b, 24), u64_at(b, 32));
    match kind {
        Kind::Sensors => {
            let (h, f) = decode_sensors(b, key.as_ref()).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(envelope(&h), fields);
            prop_assert_eq!((h.status.age, h.status.refused), (b[10], u32_at(b, 20)));
            prop_assert_eq!((f.seq, f.t.to_bits()), (h.seq, f64_at(40)));
            let mut at = 48;
            if h.channels.has_base() {
                let base =
                    [f.lean[0], f.lean[1], f.yaw, f.rate[0], f.rate[1], f.rate[2], f.ball_angle[0], f.ball_angle[1]];
                for (k, x) in base.iter().enumerate() {
                    prop_assert_eq!(x.to_bits(), f64_at(48 + 8 * k));
                }
                prop_assert_eq!(f.legs_deployed, u32_at(b, 112));
                at = 120;
            }
            for j in 0..MAX_ARM {
                let got = [f.arm_position[j], f.arm_position_incremental[j], f.arm_torque[j]].map(f64::to_bits);
                if h.channels.joints().any(|k| k == j) {
                    prop_assert_eq!(got, [f64_at(at), f64_at(at + 8), f64_at(at + 16)], "joint {}", j);
                    at += 24;
                } else {
                    prop_assert_eq!(got, [0; 3], "joint {} is not the frame's", j);
                }
            }
            prop_assert_eq!(at + trailer, b.len());
        }
        Kind::Command => {
            let (h, c) = decode_command(b, key.as_ref()).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(envelope(&h), fields);
            prop_assert_eq!(h.status, CommandStatus::default(), "a command carries no board status");
            let mut at = 40;
            if h.channels.has_base() {
                prop_assert_eq!(
                    [c.drive[0], c.drive[1], c.yaw].map(f64::to_bits),
                    [f64_at(40), f64_at(48), f64_at(56)]
                );
                let legs = match u32_at(b, 64) {
                    1 => LegCommand::Deploy,
                    2 => LegCommand::Retract,
                    _ => LegCommand::Keep,
                };
                prop_assert_eq!(c.legs, legs);
                at = 72;
            }
            for j in 0..MAX_ARM {
                if h.channels.joints().any(|k| k == j) {
                    prop_assert_eq!(c.arm[j].to_bits(), f64_at(at), "joint {}", j);
                    at += 8;
                } else {
                    prop_assert_eq!(c.arm[j].to_bits(), 0, "joint {} is not the frame's", j);
                }
            }
            prop_assert_eq!(at + trailer, b.len());
        }
    }
    Ok(())
}

/// The decoder's verdict on `b` for both kinds, with the key and without, is the layout's;
/// what it refuses intact it names unauthenticated; and what it accepts it reads right.
fn judge_both_kinds(b: &[u8]) -> Result<(), TestCaseError> {
    for kind in [Kind::Sensors, Kind::Command] {
        for keyed in [false, true] {
            let key = link_key(keyed);
            let opened = open(b, kind, key.as_ref()).map(|f| f.header);
            let valid = spec_valid(b, kind, keyed);
            prop_assert_eq!(opened.is_ok(), valid, "{:?} keyed {} {:?} on {:02x?}", kind, keyed, opened, b);
            if let Err(e) = opened {
                prop_assert_eq!(e.is_unauthenticated(), intact(b, kind as u8), "{:?}", e);
            }
            let decoded = match kind {
                Kind::Sensors => decode_sensors(b, key.as_ref()).map(|d| d.0),
                Kind::Command => decode_command(b, key.as_ref()).map(|d| d.0),
            };
            prop_assert_eq!(decoded, opened);
            if opened.is_ok() {
                check_accepted(b, kind, keyed)?;
            }
        }
    }
    Ok(())
}

/// Random bytes, bare or behind a valid start (magic; magic, version and kind; those and flags
/// 0 or 1), optionally sealed with a valid CRC or tag and CRC, so that the deeper checks are
/// reached too.
fn arbitrary_datagram() -> impl Strategy<Value = Vec<u8>> {
    (prop::collection::vec(any::<u8>(), 0..1100), 0u8..4, any::<bool>(), any::<bool>(), reseal()).prop_map(
        |(mut b, prefix, sensors, flag, reseal)| {
            let kind = if sensors { 1 } else { 2 };
            let head: &[u8] = match prefix {
                0 => &[],
                1 => b"BBOT",
                2 => &[b'B', b'B', b'O', b'T', 3, kind],
                _ => &[b'B', b'B', b'O', b'T', 3, kind, 0, 0, 0, u8::from(flag)],
            };
            for (slot, x) in b.iter_mut().zip(head) {
                *slot = *x;
            }
            match reseal {
                Reseal::None => {}
                Reseal::Crc => seal(&mut b),
                Reseal::Key => sign(&mut b, &KEY),
            }
            b
        },
    )
}

proptest! {
    #![proptest_config(config(100_000, 0x5eed_0001))]

    #[test]
    fn arbitrary_bytes_never_panic_and_are_refused_unless_the_layout_holds(b in arbitrary_datagram()) {
        judge_both_kinds(&b)?;
    }
}

proptest! {
    #![proptest_config(config(50_000, 0x5eed_0002))]

    #[test]
    fn mutated_frames_are_refused_unless_intact_and_authentic_and_forged_numbers_read_as_sent(
        (kind, frame, keyed) in valid_frame(),
        m in mutation(),
        reseal in reseal(),
    ) {
        let key = link_key(keyed);
        prop_assert!(
            spec_valid(&frame, kind, keyed) && open(&frame, kind, key.as_ref()).is_ok(),
            "the encoder's frame is intact and authentic"
        );
        let mut b = frame.clone();
        apply(&mut b, &m, reseal);
        judge_both_kinds(&b)?;
        if reseal == Reseal::None && b != frame && matches!(m, Mutation::Flip(_) | Mutation::Truncate(_) | Mutation::Extend(_)) {
            // CRC-32 catches every error of up to three bits in frames this short, and any other
            // length is refused before the CRC.
            prop_assert!(open(&b, kind, key.as_ref()).is_err(), "{:?} passed", m);
        }
        if keyed && reseal == Reseal::Crc && b != frame && intact(&b, kind as u8) {
            // A forger without the key: a frame changed anywhere fails its tag.
            prop_assert!(open(&b, kind, key.as_ref()).is_err(), "{:?} passed without the key", m);
        }
        if let (Mutation::Sequence(seq), Reseal::Key) = (&m, reseal) {
            prop_assert_eq!(open(&b, kind, key.as_ref()).map(|f| f.header.seq), Ok(*seq));
        }
    }
}

// ---- the UDP transport's accounting ----

/// Board 0 the base, board 1 the left arm, board 2 the right arm; sender 3 is no board.
const SENDERS: usize = 4;
const IDS: [u8; 3] = [0, 3, 9];

fn board_channels(board: usize) -> ChannelSet {
    let left = ChannelSet::joints_below(7);
    match board {
        0 => ChannelSet::BASE,
        1 => left,
        _ => ChannelSet::from_bits(ChannelSet::joints_below(MAX_ARM).bits() & !left.bits()).unwrap_or(left),
    }
}

/// One datagram a sender sends.
#[derive(Clone, Debug)]
enum Datagram {
    /// The sender's own valid frame numbered `ahead` past its previous valid frame (wrapping:
    /// a forged number anywhere, replays, duplicates and numbers within the window).
    Valid {
        ahead: u64,
    },
    /// The sender restarts: a new session, numbered from 1 (its next valid frames follow it).
    Restart,
    /// A valid frame of a session that is not the sender's.
    Session(u32),
    /// A valid frame claiming another id.
    Id(u8),
    /// A valid frame with another channel set.
    Channels(ChannelSet),
    /// A valid frame of the other kind, a command.
    Command,
    /// The sender's frame without a tag, or tagged with another key.
    Untagged,
    OtherKey,
    /// The sender's valid frame, mutated.
    Mutated(Mutation, Reseal),
    /// Random bytes.
    Bytes(Vec<u8>),
}

fn datagram() -> impl Strategy<Value = Datagram> {
    prop_oneof![
        6 => prop_oneof![Just(1u64), Just(0), Just(u64::MAX), 1u64..=1500, any::<u64>()]
            .prop_map(|ahead| Datagram::Valid { ahead }),
        1 => Just(Datagram::Restart),
        1 => any::<u32>().prop_map(Datagram::Session),
        1 => any::<u8>().prop_map(Datagram::Id),
        1 => channels().prop_map(Datagram::Channels),
        1 => Just(Datagram::Command),
        1 => Just(Datagram::Untagged),
        1 => Just(Datagram::OtherKey),
        3 => (mutation(), reseal()).prop_map(|(m, r)| Datagram::Mutated(m, r)),
        1 => prop::collection::vec(any::<u8>(), 0..1100).prop_map(Datagram::Bytes),
    ]
}

/// A sensor frame of board `id` owning `ch`, of session `epoch`, numbered `seq`, tagged with `key`.
fn sensors(id: u8, ch: ChannelSet, epoch: u32, seq: u64, key: Option<&LinkKey>) -> Vec<u8> {
    let mut buf = [0u8; MAX_DATAGRAM];
    let f = SensorFrame { lean: [0.01, -0.02], arm_position: [0.5; MAX_ARM], ..SensorFrame::default() };
    let h = Header { driver: id, channels: ch, epoch, seq, ..Header::default() };
    let n = encode_sensors(&h, &f, key, &mut buf);
    buf[..n].to_vec()
}

fn ok<T, E: std::fmt::Display>(r: Result<T, E>) -> T {
    r.unwrap_or_else(|e| panic!("{e}"))
}

/// The counters a datagram's fate raises: on its board (none for a stranger's) and in total.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Fate {
    Received,
    Resynchronised,
    Corrupt,
    Unauthenticated,
    Replayed,
    OutOfWindow,
    Foreign,
}

fn raise(l: &mut LinkStats, fate: Fate) {
    match fate {
        Fate::Received => l.received += 1,
        Fate::Resynchronised => {
            l.received += 1;
            l.resynchronised += 1;
        }
        Fate::Corrupt => l.corrupt += 1,
        Fate::Unauthenticated => l.unauthenticated += 1,
        Fate::Replayed => l.replayed += 1,
        Fate::OutOfWindow => l.out_of_window += 1,
        Fate::Foreign => l.foreign += 1,
    }
}

fn judged(l: &LinkStats) -> u64 {
    l.received + l.corrupt + l.unauthenticated + l.replayed + l.out_of_window + l.foreign + l.overflow
}

proptest! {
    #![proptest_config(config(2_000, 0x5eed_0003))]

    #[test]
    fn every_datagram_is_counted_once_on_the_board_it_came_from(
        script in prop::collection::vec((0..SENDERS, datagram()), 1..48),
        start in prop::collection::vec(any::<u64>(), 3),
    ) {
        let socks: Vec<UdpSocket> = (0..SENDERS).map(|_| ok(UdpSocket::bind("127.0.0.1:0"))).collect();
        let addrs: Vec<SocketAddr> = socks.iter().map(|s| ok(s.local_addr())).collect();
        let layout: Vec<DriverSpec> =
            (0..3).map(|b| DriverSpec { id: IDS[b], address: addrs[b], channels: board_channels(b) }).collect();
        let key = link_key(true);
        let mut t = ok(UdpTransport::new(
            ok("127.0.0.1:0".parse()),
            &layout,
            MAX_ARM,
            Duration::from_millis(4),
            Duration::from_millis(2),
            0.002,
            key,
        ));
        let to = t.local_addr().unwrap_or_else(|| panic!("no address"));
        let key = key.as_ref();
        let other = LinkKey::from_bytes(*b"another robot!!!");
        // The oracle: PROTOCOL.md's validation order, each board's window apart.
        let mut windows = [SessionWindow::default(); 3];
        let mut boards = [LinkStats::default(); 3];
        let mut total = LinkStats::default();
        let mut seqs = [start[0], start[1], start[2]];
        let mut epochs = [1u32; 3];
        let mut buf = [0u8; MAX_DATAGRAM];
        for (sender, d) in &script {
            let board = (*sender).min(2);
            let (id, ch, epoch) = (IDS[board], board_channels(board), epochs[board]);
            let next = seqs[board].wrapping_add(1);
            let bytes = match d {
                Datagram::Valid { ahead } => {
                    seqs[board] = seqs[board].wrapping_add(*ahead);
                    sensors(id, ch, epoch, seqs[board], key)
                }
                Datagram::Restart => {
                    epochs[board] = epoch.wrapping_add(1);
                    seqs[board] = 1;
                    sensors(id, ch, epochs[board], 1, key)
                }
                Datagram::Session(e) => sensors(id, ch, *e, next, key),
                Datagram::Id(other) => sensors(*other, ch, epoch, next, key),
                Datagram::Channels(other) => sensors(id, *other, epoch, next, key),
                Datagram::Command => {
                    let h = Header { driver: id, channels: ch, epoch, seq: next, ..Header::default() };
                    let n = encode_command(&h, &ActuatorCommand::default(), key, &mut buf);
                    buf[..n].to_vec()
                }
                Datagram::Untagged => sensors(id, ch, epoch, next, None),
                Datagram::OtherKey => sensors(id, ch, epoch, next, Some(&other)),
                Datagram::Mutated(m, reseal) => {
                    let mut b = sensors(id, ch, epoch, next, key);
                    apply(&mut b, m, *reseal);
                    b
                }
                Datagram::Bytes(b) => b.clone(),
            };
            let fate = if *sender == 3 {
                None
            } else if !intact(&bytes, Kind::Sensors as u8) {
                Some(Fate::Corrupt)
            } else if !authentic(&bytes, Some(&KEY)) {
                Some(Fate::Unauthenticated)
            } else if bytes[8] != id {
                Some(Fate::Foreign)
            } else if u32_at(&bytes, 12) != ch.bits() {
                Some(Fate::Corrupt)
            } else {
                Some(match windows[board].judge(u32_at(&bytes, 16), u64_at(&bytes, 24)) {
                    Verdict::Accepted => Fate::Received,
                    Verdict::Resynchronised => Fate::Resynchronised,
                    Verdict::Replayed => Fate::Replayed,
                    Verdict::Ahead | Verdict::OtherSession => Fate::OutOfWindow,
                })
            };
            match fate {
                Some(f) => {
                    raise(&mut boards[board], f);
                    raise(&mut total, f);
                }
                None => raise(&mut total, Fate::Foreign),
            }
            prop_assert_eq!(ok(socks[*sender].send_to(&bytes, to)), bytes.len());
        }
        let sent = script.len() as u64;
        let end = Instant::now() + Duration::from_secs(2);
        while judged(&t.link()) < sent && Instant::now() < end {
            let _ = t.read();
        }
        let (link, drivers) = (t.link(), t.drivers());
        prop_assert_eq!(judged(&link), sent, "every datagram counted once: {:?}", link);
        prop_assert_eq!(link.overflow, 0);
        // A forger with the key may claim any refusal count; what the boards say is not judged here.
        prop_assert_eq!(LinkStats { lost: 0, refused_commands: 0, ..link }, total);
        for (b, expected) in boards.iter().enumerate() {
            prop_assert_eq!(LinkStats { lost: 0, refused_commands: 0, ..drivers.links[b] }, *expected, "board {}", b);
        }
        let stranger = script.iter().filter(|(s, _)| *s == 3).count() as u64;
        let on_boards: u64 = drivers.active().iter().map(judged).sum();
        prop_assert_eq!(on_boards + stranger, sent, "a stranger's datagrams are on no board");
    }
}
