//! UDP to the motor-driver boards (4.3.3), protocol v3 of `crates/io/PROTOCOL.md`: one
//! endpoint per board, each owning its channels ([`ChannelSet`]). Each period the transport
//! waits (up to the timeout) for every board's sensor frame and assembles the full
//! [`SensorFrame`]; a board whose frame is missing is a loss for that board and its last values
//! stay in the frame. It accepts frames only from the configured addresses, carrying that
//! address's driver id and channels, intact, authentic (with the robot's key) and within that
//! board's session window; everything else is counted per board in [`LinkStats`] and never
//! acted on. No allocation per frame.

use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};

use crate::auth::{new_epoch, LinkKey};
pub use crate::frames::{
    decode_command, decode_sensors, encode_command, encode_sensors, open, ChannelSet, CommandStatus, FrameError,
    Header, Kind, MAX_DATAGRAM, VERSION,
};
use crate::messages::{ActuatorCommand, SensorFrame, MAX_ARM};
use crate::sequence::{SessionWindow, Verdict};
use crate::{DriverLinks, LinkStats, Transport, TransportError, MAX_DRIVERS};

/// Block until `socket` is readable or `timeout` passes (ppoll: nanosecond timeouts, unlike
/// SO_RCVTIMEO's jiffies).
pub fn wait_readable(socket: &UdpSocket, timeout: Duration) {
    let mut fd = libc::pollfd { fd: socket.as_raw_fd(), events: libc::POLLIN, revents: 0 };
    let ts =
        libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: timeout.subsec_nanos() as libc::c_long };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    unsafe { libc::ppoll(&mut fd, 1, &ts, std::ptr::null()) };
}

/// One driver board as the link knows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DriverSpec {
    /// The board's id (0..16), carried in every frame.
    pub id: u8,
    pub address: SocketAddr,
    pub channels: ChannelSet,
}

/// Why the link could not be opened.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UdpError {
    #[error("cannot bind {addr}: {reason}")]
    Bind { addr: SocketAddr, reason: String },
    #[error("{count} drivers configured; 1 to 16")]
    DriverCount { count: usize },
    #[error("driver id {id} is beyond 15")]
    IdRange { id: u8 },
    #[error("driver id {id} is given twice")]
    DuplicateId { id: u8 },
    #[error("driver address {address} is given twice")]
    DuplicateAddress { address: SocketAddr },
    #[error("driver {id} owns no channel")]
    NoChannels { id: u8 },
    #[error("channel mask {mask:#x} of driver {id} is owned by another driver too")]
    SharedChannels { id: u8, mask: u32 },
    #[error("channel mask {mask:#x} is owned by no driver")]
    Unowned { mask: u32 },
    #[error("driver {id} owns channels {mask:#x} the robot does not have")]
    NoSuchChannels { id: u8, mask: u32 },
    #[error("cannot size the receive buffer to {bytes} bytes: {reason}")]
    ReceiveBuffer { bytes: usize, reason: String },
    #[error("no session epoch: {0}")]
    Epoch(String),
}

#[derive(Clone, Copy, Debug)]
struct Peer {
    spec: DriverSpec,
    window: SessionWindow,
    /// The command status of the board's last accepted frame, and its session.
    status: Option<(u32, CommandStatus)>,
    /// A frame arrived this period.
    fresh: bool,
    /// A frame arrived since the link opened.
    heard: bool,
    link: LinkStats,
}

/// The daemon's end of the link.
pub struct UdpTransport {
    socket: UdpSocket,
    peers: [Option<Peer>; MAX_DRIVERS],
    n: usize,
    /// Index of the board owning the base channels (IMU, drive encoders).
    base: usize,
    /// The assembled frame: every board's newest values.
    frame: SensorFrame,
    timeout: Duration,
    assembly: Duration,
    period: f64,
    /// The robot's link key: every frame either way is tagged with it and checked.
    key: Option<LinkKey>,
    /// This daemon's session of commands, and their sequence number in it.
    epoch: u32,
    seq: u64,
    origin: Instant,
    link: LinkStats,
    /// The socket's drop count when the counters were last cleared.
    drops_at_clear: u32,
    buf: [u8; MAX_DATAGRAM],
}

/// Check a layout: 1..=16 boards, distinct ids (< 16) and addresses, disjoint channel sets
/// that cover the base and the arm joints `0..n_arm` exactly.
pub fn check_layout(drivers: &[DriverSpec], n_arm: usize) -> Result<usize, UdpError> {
    if drivers.is_empty() || drivers.len() > MAX_DRIVERS {
        return Err(UdpError::DriverCount { count: drivers.len() });
    }
    let mut owned = ChannelSet::EMPTY;
    for (i, d) in drivers.iter().enumerate() {
        if usize::from(d.id) >= MAX_DRIVERS {
            return Err(UdpError::IdRange { id: d.id });
        }
        let earlier = drivers.get(..i).unwrap_or(&[]);
        if earlier.iter().any(|e| e.id == d.id) {
            return Err(UdpError::DuplicateId { id: d.id });
        }
        if earlier.iter().any(|e| e.address == d.address) {
            return Err(UdpError::DuplicateAddress { address: d.address });
        }
        if d.channels.is_empty() {
            return Err(UdpError::NoChannels { id: d.id });
        }
        let shared = owned.intersection(d.channels);
        if !shared.is_empty() {
            return Err(UdpError::SharedChannels { id: d.id, mask: shared.bits() });
        }
        owned = owned.union(d.channels);
    }
    let all = ChannelSet::BASE.union(ChannelSet::joints_below(n_arm));
    let missing = all.bits() & !owned.bits();
    if missing != 0 {
        return Err(UdpError::Unowned { mask: missing });
    }
    let extra = owned.bits() & !all.bits();
    if extra != 0 {
        return Err(UdpError::NoSuchChannels {
            id: drivers.iter().find(|d| d.channels.bits() & extra != 0).map_or(0, |d| d.id),
            mask: extra,
        });
    }
    Ok(drivers.iter().position(|d| d.channels.has_base()).unwrap_or(0))
}

impl UdpTransport {
    /// Bind `bind`; talk to `drivers` only (a valid layout for `n_arm` arm joints), tagging
    /// and checking every frame with `key`; a read waits at most `timeout` for the first
    /// board's frame of a period, and from that frame at most `assembly` for the others (the
    /// boards send at the same instant; a window anchored on the period's first frame keeps a
    /// lost frame from pushing the loop out of step with the boards). The commands are of a
    /// new random session.
    pub fn new(
        bind: SocketAddr,
        drivers: &[DriverSpec],
        n_arm: usize,
        timeout: Duration,
        assembly: Duration,
        period: f64,
        key: Option<LinkKey>,
    ) -> Result<UdpTransport, UdpError> {
        let base = check_layout(drivers, n_arm.min(MAX_ARM))?;
        let epoch = new_epoch().map_err(|e| UdpError::Epoch(e.to_string()))?;
        let socket = UdpSocket::bind(bind).map_err(|e| UdpError::Bind { addr: bind, reason: e.to_string() })?;
        socket.set_nonblocking(true).map_err(|e| UdpError::Bind { addr: bind, reason: e.to_string() })?;
        let mut peers = [None; MAX_DRIVERS];
        for (slot, d) in peers.iter_mut().zip(drivers) {
            *slot = Some(Peer {
                spec: *d,
                window: SessionWindow::default(),
                status: None,
                fresh: false,
                heard: false,
                link: LinkStats::default(),
            });
        }
        let frame = SensorFrame { n_arm: n_arm.min(MAX_ARM) as u32, ..SensorFrame::default() };
        Ok(UdpTransport {
            socket,
            peers,
            n: drivers.len(),
            base,
            frame,
            timeout,
            assembly: assembly.min(timeout),
            period,
            key,
            epoch,
            seq: 0,
            origin: Instant::now(),
            link: LinkStats::default(),
            drops_at_clear: 0,
            buf: [0; MAX_DATAGRAM],
        })
    }

    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.socket.local_addr().ok()
    }

    /// Every board has sent at least one acceptable frame.
    pub fn all_heard(&self) -> bool {
        self.peers.iter().flatten().all(|p| p.heard)
    }

    /// Ask for a receive buffer of `bytes` (SO_RCVBUF) and return how much of the request the
    /// kernel honoured: it caps the request at net.core.rmem_max, and reports twice what it
    /// honoured (the rest is its bookkeeping). The buffer holds the frames that come while the
    /// daemon is held off the CPU; what does not fit is dropped by the kernel and counted as
    /// `overflow`.
    pub fn reserve_receive_buffer(&self, bytes: usize) -> Result<usize, UdpError> {
        let fail = |e: std::io::Error| UdpError::ReceiveBuffer { bytes, reason: e.to_string() };
        let want = libc::c_int::try_from(bytes)
            .map_err(|_| UdpError::ReceiveBuffer { bytes, reason: "beyond the largest socket buffer".into() })?;
        // SAFETY: a valid socket and a c_int option value of the size given.
        let set = unsafe {
            libc::setsockopt(
                self.socket.as_raw_fd(),
                libc::SOL_SOCKET,
                libc::SO_RCVBUF,
                (&want as *const libc::c_int).cast(),
                std::mem::size_of_val(&want) as libc::socklen_t,
            )
        };
        if set != 0 {
            return Err(fail(std::io::Error::last_os_error()));
        }
        let mut reported: libc::c_int = 0;
        self.socket_option(libc::SO_RCVBUF, &mut reported).map_err(fail)?;
        Ok(usize::try_from(reported / 2).unwrap_or(0))
    }

    /// The kernel's count of datagrams the socket dropped (SO_MEMINFO; a u32 that wraps).
    fn socket_drops(&self) -> Option<u32> {
        let mut info = [0u32; libc::SK_MEMINFO_DROPS as usize + 1];
        self.socket_option(libc::SO_MEMINFO, &mut info).ok()?;
        info.last().copied()
    }

    /// Read socket option `name` (SOL_SOCKET) into `value`.
    fn socket_option<T: Copy>(&self, name: libc::c_int, value: &mut T) -> std::io::Result<()> {
        let mut len = std::mem::size_of::<T>() as libc::socklen_t;
        // SAFETY: a valid socket and an out-value of `len` bytes; the kernel writes at most that.
        let read = unsafe {
            libc::getsockopt(self.socket.as_raw_fd(), libc::SOL_SOCKET, name, (value as *mut T).cast(), &mut len)
        };
        if read == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }

    /// Forget the counters (after the start-up wait for the boards).
    pub fn clear_link(&mut self) {
        self.drops_at_clear = self.socket_drops().unwrap_or(0);
        self.link = LinkStats::default();
        for p in self.peers.iter_mut().flatten() {
            p.link = LinkStats::default();
        }
    }

    /// Judge one datagram and apply it when acceptable.
    fn judge(&mut self, len: usize, from: SocketAddr) {
        let Some(peer) = self.peers.iter_mut().flatten().find(|p| p.spec.address == from) else {
            self.link.foreign += 1;
            return;
        };
        let frame = match open(self.buf.get(..len).unwrap_or(&[]), Kind::Sensors, self.key.as_ref()) {
            Ok(frame) => frame,
            Err(e) if e.is_unauthenticated() => {
                peer.link.unauthenticated += 1;
                self.link.unauthenticated += 1;
                return;
            }
            Err(_) => {
                peer.link.corrupt += 1;
                self.link.corrupt += 1;
                return;
            }
        };
        let h = frame.header;
        if h.driver != peer.spec.id {
            // From a board's address but claiming another board: miswired or spoofed.
            peer.link.foreign += 1;
            self.link.foreign += 1;
            return;
        }
        if h.channels != peer.spec.channels {
            // The board and the config disagree on what it owns: its layout cannot be read.
            peer.link.corrupt += 1;
            self.link.corrupt += 1;
            return;
        }
        match peer.window.judge(h.epoch, h.seq) {
            Verdict::Accepted => {}
            Verdict::Resynchronised => {
                peer.link.resynchronised += 1;
                self.link.resynchronised += 1;
            }
            Verdict::Replayed => {
                peer.link.replayed += 1;
                self.link.replayed += 1;
                return;
            }
            Verdict::Ahead | Verdict::OtherSession => {
                peer.link.out_of_window += 1;
                self.link.out_of_window += 1;
                return;
            }
        }
        // The board counts its refusals from its session's start.
        let refused = match peer.status {
            Some((epoch, before)) if epoch == h.epoch => h.status.refused.wrapping_sub(before.refused),
            _ => h.status.refused,
        };
        peer.status = Some((h.epoch, h.status));
        peer.link.refused_commands += u64::from(refused);
        self.link.refused_commands += u64::from(refused);
        peer.fresh = true;
        peer.heard = true;
        peer.link.received += 1;
        self.link.received += 1;
        frame.sensors_into(&mut self.frame);
        if h.channels.has_base() {
            self.frame.seq = h.seq;
        }
    }

    fn all_fresh(&self) -> bool {
        self.peers.iter().flatten().all(|p| p.fresh)
    }
}

impl Transport for UdpTransport {
    /// The assembled frame once every board's frame of this period arrived, or at the
    /// deadline with the missing boards' last values; without the base board's frame (no
    /// fresh IMU to balance on) the period is lost as a whole.
    fn read(&mut self) -> Result<SensorFrame, TransportError> {
        let mut deadline = Instant::now() + self.timeout;
        let mut window = false;
        for p in self.peers.iter_mut().flatten() {
            p.fresh = false;
        }
        loop {
            loop {
                match self.socket.recv_from(&mut self.buf) {
                    Ok((len, from)) => self.judge(len, from),
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(_) => break,
                }
            }
            if self.all_fresh() {
                break;
            }
            if !window && self.peers.iter().flatten().any(|p| p.fresh) {
                // The period's first frame is here: the others have the assembly window.
                window = true;
                deadline = deadline.min(Instant::now() + self.assembly);
            }
            match deadline.checked_duration_since(Instant::now()) {
                Some(left) if !left.is_zero() => wait_readable(&self.socket, left),
                _ => break,
            }
        }
        for p in self.peers.iter_mut().flatten().filter(|p| !p.fresh) {
            p.link.lost += 1;
            self.link.lost += 1;
        }
        if let Some(drops) = self.socket_drops() {
            self.link.overflow = u64::from(drops.wrapping_sub(self.drops_at_clear));
        }
        match self.peers.get(self.base).copied().flatten() {
            Some(base) if base.fresh => Ok(self.frame),
            _ => Err(TransportError::Timeout),
        }
    }

    /// Each board its own command frame with its channels only.
    fn write(&mut self, command: &ActuatorCommand) -> Result<(), TransportError> {
        self.seq += 1;
        let stamp_ns = u64::try_from(self.origin.elapsed().as_nanos()).unwrap_or(u64::MAX);
        for p in self.peers.iter().flatten() {
            let h = Header {
                driver: p.spec.id,
                channels: p.spec.channels,
                epoch: self.epoch,
                seq: self.seq,
                stamp_ns,
                status: CommandStatus::default(),
            };
            let len = encode_command(&h, command, self.key.as_ref(), &mut self.buf);
            // A full socket buffer drops this command: the board reuses its last one.
            let _ = self.socket.send_to(self.buf.get(..len).unwrap_or(&[]), p.spec.address);
        }
        Ok(())
    }

    fn period(&self) -> f64 {
        self.period
    }

    fn link(&self) -> LinkStats {
        self.link
    }

    fn drivers(&self) -> DriverLinks {
        let mut d = DriverLinks { n: self.n, base: self.base, ..DriverLinks::default() };
        for ((slot, age), p) in d.links.iter_mut().zip(d.command_age.iter_mut()).zip(self.peers.iter()) {
            if let Some(p) = p {
                *slot = p.link;
                *age = p.status.map_or(0, |(_, s)| s.age);
            }
        }
        d
    }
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
            f.arm_torque[i] = -(i as f64);
        }
        f
    }

    fn ok<T, E: std::fmt::Display>(r: Result<T, E>) -> T {
        r.unwrap_or_else(|e| panic!("{e}"))
    }

    fn sock() -> (UdpSocket, SocketAddr) {
        let s = ok(UdpSocket::bind("127.0.0.1:0"));
        let a = ok(s.local_addr());
        (s, a)
    }

    fn spec(id: u8, address: SocketAddr, channels: ChannelSet) -> DriverSpec {
        DriverSpec { id, address, channels }
    }

    #[test]
    fn a_layout_owns_every_channel_exactly_once() {
        let a: Vec<SocketAddr> = (0..3).map(|k| ok(format!("127.0.0.1:{}", 47200 + k).parse())).collect();
        let left = ChannelSet::joints_below(7);
        let right =
            ChannelSet::from_bits(ChannelSet::joints_below(14).bits() & !left.bits()).unwrap_or_else(|| panic!("mask"));
        let good = [spec(0, a[0], ChannelSet::BASE), spec(1, a[1], left), spec(2, a[2], right)];
        assert_eq!(check_layout(&good, 14), Ok(0));
        let mut l = good;
        l[2].id = 1;
        assert_eq!(check_layout(&l, 14), Err(UdpError::DuplicateId { id: 1 }));
        let mut l = good;
        l[2].address = a[0];
        assert_eq!(check_layout(&l, 14), Err(UdpError::DuplicateAddress { address: a[0] }));
        let mut l = good;
        l[2].channels = right.union(ChannelSet::BASE);
        assert_eq!(check_layout(&l, 14), Err(UdpError::SharedChannels { id: 2, mask: 1 }));
        assert_eq!(check_layout(&good[..2], 14), Err(UdpError::Unowned { mask: right.bits() }));
        assert_eq!(
            check_layout(&good, 4),
            Err(UdpError::NoSuchChannels {
                id: 1,
                mask: ChannelSet::joints_below(14).bits() & !ChannelSet::joints_below(4).bits()
            })
        );
        let mut l = good;
        l[1].id = 16;
        assert_eq!(check_layout(&l, 14), Err(UdpError::IdRange { id: 16 }));
        assert_eq!(check_layout(&[], 14), Err(UdpError::DriverCount { count: 0 }));
    }

    /// A base board and one board for all arm joints, on loopback.
    struct Bench {
        t: UdpTransport,
        to: SocketAddr,
        base: UdpSocket,
        arms: UdpSocket,
        stranger: UdpSocket,
    }

    const KEY: LinkKey = LinkKey::from_bytes(*b"udp test key 16b");

    fn bench() -> Bench {
        let (base, ba) = sock();
        let (arms, aa) = sock();
        let (stranger, _) = sock();
        let layout = [spec(0, ba, ChannelSet::BASE), spec(5, aa, ChannelSet::joints_below(14))];
        let t = ok(UdpTransport::new(
            ok("127.0.0.1:0".parse()),
            &layout,
            14,
            Duration::from_millis(30),
            Duration::from_millis(20),
            0.002,
            Some(KEY),
        ));
        let to = t.local_addr().unwrap_or_else(|| panic!("no address"));
        Bench { t, to, base, arms, stranger }
    }

    /// A board's frame of session 1, tagged with the robot's key.
    fn send(s: &UdpSocket, to: SocketAddr, id: u8, channels: ChannelSet, f: &SensorFrame, seq: u64, corrupt: bool) {
        let h = Header { driver: id, channels, epoch: 1, seq, ..Header::default() };
        send_as(s, to, &h, f, Some(&KEY), corrupt);
    }

    fn send_as(s: &UdpSocket, to: SocketAddr, h: &Header, f: &SensorFrame, key: Option<&LinkKey>, corrupt: bool) {
        let mut b = [0u8; MAX_DATAGRAM];
        let n = encode_sensors(h, f, key, &mut b);
        if corrupt {
            b[48] ^= 0xff;
        }
        ok(s.send_to(&b[..n], to));
    }

    #[test]
    fn the_frame_is_assembled_from_every_board_and_a_missing_board_keeps_its_last_values() {
        let mut b = bench();
        let arms = ChannelSet::joints_below(14);
        send(&b.base, b.to, 0, ChannelSet::BASE, &frame(), 1, false);
        send(&b.arms, b.to, 5, arms, &frame(), 1, false);
        let f = ok(b.t.read());
        assert_eq!(f, SensorFrame { seq: 1, arm_position_incremental: [0.0; MAX_ARM], ..frame() });
        assert!(b.t.all_heard());
        // The arm board misses a period: its values stay, its loss is its own.
        let moved = SensorFrame { lean: [0.02, 0.0], arm_position: [9.0; MAX_ARM], ..frame() };
        send(&b.base, b.to, 0, ChannelSet::BASE, &moved, 2, false);
        let f = ok(b.t.read());
        assert_eq!((f.lean, f.arm_position, f.seq), ([0.02, 0.0], frame().arm_position, 2));
        let d = b.t.drivers();
        assert_eq!((d.n, d.base), (2, 0));
        assert_eq!(d.links[0], LinkStats { received: 2, ..LinkStats::default() });
        assert_eq!(d.links[1], LinkStats { received: 1, lost: 1, ..LinkStats::default() });
        // Without the base board the period is lost; the arm values that came are kept.
        send(&b.arms, b.to, 5, arms, &moved, 2, false);
        assert_eq!(b.t.read(), Err(TransportError::Timeout));
        send(&b.base, b.to, 0, ChannelSet::BASE, &frame(), 3, false);
        send(&b.arms, b.to, 5, arms, &moved, 3, false);
        assert_eq!(ok(b.t.read()).arm_position, [9.0; MAX_ARM]);
        assert_eq!(b.t.link(), LinkStats { received: 6, lost: 2, ..LinkStats::default() });
    }

    #[test]
    fn frames_the_receive_buffer_cannot_hold_are_counted_as_overflow() {
        let mut b = bench();
        let cap = std::fs::read_to_string("/proc/sys/net/core/rmem_max")
            .ok()
            .and_then(|s| s.trim().parse::<usize>().ok())
            .unwrap_or_else(|| panic!("rmem_max"));
        let want = cap.min(1 << 20);
        assert_eq!(ok(b.t.reserve_receive_buffer(want)), want, "the whole request up to rmem_max");
        let small = ok(b.t.reserve_receive_buffer(1));
        assert!(small < 8 * 1024, "{small}");
        // A stall: 200 base frames come before the daemon reads; the few that fit are judged.
        let sent = 200;
        for seq in 1..=sent {
            send(&b.base, b.to, 0, ChannelSet::BASE, &frame(), seq, false);
        }
        send(&b.arms, b.to, 5, ChannelSet::joints_below(14), &frame(), 1, false);
        let _ = b.t.read();
        let l = b.t.link();
        assert!(l.overflow > 0 && l.received < sent, "{l:?}");
        assert_eq!(l.received + l.overflow, sent + 1, "every frame is either read or counted dropped: {l:?}");
        b.t.clear_link();
        send(&b.base, b.to, 0, ChannelSet::BASE, &frame(), sent + 1, false);
        send(&b.arms, b.to, 5, ChannelSet::joints_below(14), &frame(), 2, false);
        assert!(b.t.read().is_ok());
        assert_eq!(b.t.link(), LinkStats { received: 2, ..LinkStats::default() }, "cleared with the others");
    }

    #[test]
    fn only_intact_newer_frames_with_their_own_id_from_a_configured_board_are_accepted() {
        let mut b = bench();
        let arms = ChannelSet::joints_below(14);
        send(&b.base, b.to, 0, ChannelSet::BASE, &frame(), 5, false);
        send(&b.arms, b.to, 5, arms, &frame(), 5, false);
        assert_eq!(ok(b.t.read()).seq, 5);
        // Base: a stranger's copy, a replay, a corrupt one; arm board: a frame claiming to be
        // the base, and one with the wrong channels.
        let strange = SensorFrame { lean: [0.3, 0.3], ..frame() };
        send(&b.stranger, b.to, 0, ChannelSet::BASE, &strange, 6, false);
        send(&b.base, b.to, 0, ChannelSet::BASE, &strange, 5, false);
        send(&b.base, b.to, 0, ChannelSet::BASE, &strange, 7, true);
        send(&b.arms, b.to, 0, ChannelSet::BASE, &strange, 8, false);
        send(&b.arms, b.to, 5, ChannelSet::joints_below(7), &strange, 9, false);
        assert_eq!(b.t.read(), Err(TransportError::Timeout));
        let d = b.t.drivers();
        let l = LinkStats::default();
        assert_eq!(d.links[0], LinkStats { received: 1, lost: 1, corrupt: 1, replayed: 1, ..l });
        assert_eq!(d.links[1], LinkStats { received: 1, lost: 1, corrupt: 1, foreign: 1, ..l });
        assert_eq!(
            b.t.link(),
            LinkStats { received: 2, lost: 2, corrupt: 2, replayed: 1, foreign: 2, ..l },
            "the stranger is foreign on no board"
        );
        // The newest queued frame wins; the arm board's sequence is its own.
        send(&b.base, b.to, 0, ChannelSet::BASE, &frame(), 8, false);
        send(&b.base, b.to, 0, ChannelSet::BASE, &strange, 9, false);
        send(&b.arms, b.to, 5, arms, &frame(), 6, false);
        std::thread::sleep(Duration::from_millis(5));
        let f = ok(b.t.read());
        assert_eq!((f.seq, f.lean), (9, strange.lean), "the newest queued frame");
        ok(b.t.write(&ActuatorCommand { drive: [1.0, 2.0], arm: [3.0; MAX_ARM], ..ActuatorCommand::default() }));
        for (s, id, channels) in [(&b.base, 0, ChannelSet::BASE), (&b.arms, 5, arms)] {
            ok(s.set_read_timeout(Some(Duration::from_secs(2))));
            let mut buf = [0u8; MAX_DATAGRAM];
            let (n, from) = ok(s.recv_from(&mut buf));
            assert_eq!(from, b.to);
            assert!(decode_command(&buf[..n], None).is_err(), "commands are tagged too");
            let (h, c) = ok(decode_command(&buf[..n], Some(&KEY)));
            assert_eq!((h.driver, h.channels, h.seq, h.epoch), (id, channels, 1, b.t.epoch));
            assert_eq!(
                (c.drive, c.arm),
                if id == 0 { ([1.0, 2.0], [0.0; MAX_ARM]) } else { ([0.0; 2], [3.0; MAX_ARM]) }
            );
        }
    }

    #[test]
    fn one_frame_numbered_at_the_end_of_the_counter_blinds_no_board_and_a_restarted_board_resyncs() {
        let mut b = bench();
        let arms = ChannelSet::joints_below(14);
        let both = |b: &Bench, seq: u64| {
            send(&b.base, b.to, 0, ChannelSet::BASE, &frame(), seq, false);
            send(&b.arms, b.to, 5, arms, &frame(), seq, false);
        };
        for seq in 1..=3 {
            both(&b, seq);
            assert!(b.t.read().is_ok());
        }
        // Issue 16, observation 1: one CRC-valid base frame numbered 2^64 - 1 made every later
        // real base frame read as replayed, and the daemon stopped for the base's silence.
        send(&b.base, b.to, 0, ChannelSet::BASE, &frame(), u64::MAX, false);
        for seq in 4..=10 {
            both(&b, seq);
            assert_eq!(ok(b.t.read()).seq, seq, "the base's real frame {seq}");
        }
        assert_eq!(b.t.drivers().links[0].out_of_window, 1, "the forged frame, counted");
        // The base board reboots: a new session, numbered from 1. Its first frames are refused,
        // until the fifth consecutive one opens the session.
        let mut read = Vec::new();
        for seq in 1..=7 {
            let h = Header { driver: 0, channels: ChannelSet::BASE, epoch: 2, seq, ..Header::default() };
            send_as(&b.base, b.to, &h, &frame(), Some(&KEY), false);
            send(&b.arms, b.to, 5, arms, &frame(), 10 + seq, false);
            read.push(b.t.read().ok().map(|f| f.seq));
        }
        assert_eq!(
            read,
            [None, None, None, None, Some(5), Some(6), Some(7)],
            "from the restarted board's fifth frame on"
        );
        let l = b.t.drivers().links[0];
        assert_eq!((l.out_of_window, l.resynchronised), (5, 1));
    }

    #[test]
    fn frames_without_the_robots_key_are_refused_and_counted_unauthenticated() {
        let mut b = bench();
        let arms = ChannelSet::joints_below(14);
        let other = LinkKey::from_bytes(*b"not the robot's!");
        let h = Header { driver: 0, channels: ChannelSet::BASE, epoch: 1, seq: 1, ..Header::default() };
        // Issue 16, observation 2: a forged 20 deg lean from the base board's own address.
        let forged = SensorFrame { lean: [0.35, 0.0], ..frame() };
        send_as(&b.base, b.to, &h, &forged, None, false);
        send_as(&b.base, b.to, &Header { seq: 2, ..h }, &forged, Some(&other), false);
        send(&b.arms, b.to, 5, arms, &frame(), 1, false);
        assert_eq!(b.t.read(), Err(TransportError::Timeout), "no base frame is acted on");
        let l = b.t.drivers().links[0];
        assert_eq!((l.received, l.unauthenticated, l.corrupt), (0, 2, 0));
        send(&b.base, b.to, 0, ChannelSet::BASE, &frame(), 3, false);
        send(&b.arms, b.to, 5, arms, &frame(), 2, false);
        assert_eq!(ok(b.t.read()).lean, frame().lean, "the real board's frame");
    }

    #[test]
    fn the_boards_command_status_is_read_per_board_and_refusals_summed_per_session() {
        let mut b = bench();
        let arms = ChannelSet::joints_below(14);
        let status = |age, refused| CommandStatus { age, refused };
        let steps = [(1, 0, status(0, 0)), (1, 1, status(0, 7)), (1, 2, status(30, 9)), (2, 3, status(0, 4))];
        let mut seen = Vec::new();
        let mut arm_seq = 0;
        let mut arm = |b: &Bench| {
            arm_seq += 1;
            send(&b.arms, b.to, 5, arms, &frame(), arm_seq, false);
        };
        for (epoch, seq, st) in steps {
            let h =
                Header { driver: 0, channels: ChannelSet::BASE, epoch, seq: seq + 1, status: st, ..Header::default() };
            if epoch == 2 {
                // A new session opens on its fifth frame; the first four are refused.
                for s in 0..4 {
                    send_as(
                        &b.base,
                        b.to,
                        &Header { seq: s + 1, status: status(0, 0), ..h },
                        &frame(),
                        Some(&KEY),
                        false,
                    );
                    arm(&b);
                    let _ = b.t.read();
                }
                send_as(&b.base, b.to, &Header { seq: 5, ..h }, &frame(), Some(&KEY), false);
            } else {
                send_as(&b.base, b.to, &h, &frame(), Some(&KEY), false);
            }
            arm(&b);
            assert!(b.t.read().is_ok());
            let d = b.t.drivers();
            seen.push((d.command_age[0], d.links[0].refused_commands));
        }
        assert_eq!(seen, [(0, 0), (0, 7), (30, 9), (0, 13)], "the new session's 4 count from its start");
    }
}
