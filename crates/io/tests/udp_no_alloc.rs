//! The UDP transport's read and write, as the control thread calls them every period, touch
//! no heap: frames are decoded from and encoded into fixed buffers, the boards' state is
//! fixed-size, and the tags are computed on the stack. A counting global allocator wraps
//! `System`, per thread.

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use ballbot_io::auth::LinkKey;
use ballbot_io::udp::{encode_sensors, ChannelSet, DriverSpec, Header, MAX_DATAGRAM};
use ballbot_io::{ActuatorCommand, SensorFrame, Transport, UdpTransport, MAX_ARM};
use ballbot_testkit::allocations_during;

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

fn ok<T, E: std::fmt::Display>(r: Result<T, E>) -> T {
    r.unwrap_or_else(|e| panic!("{e}"))
}

fn board() -> (UdpSocket, SocketAddr) {
    let s = ok(UdpSocket::bind("127.0.0.1:0"));
    let a = ok(s.local_addr());
    (s, a)
}

const KEY: LinkKey = LinkKey::from_bytes(*b"no-alloc key 16b");

#[test]
fn reading_and_writing_every_period_allocates_nothing() {
    // The base board and the 14 joint boards of the robot, one socket each.
    let boards: Vec<(UdpSocket, SocketAddr)> = (0..15).map(|_| board()).collect();
    let layout: Vec<DriverSpec> = boards
        .iter()
        .enumerate()
        .map(|(i, (_, a))| {
            let channels = if i == 0 { ChannelSet::BASE } else { ok(ChannelSet::joint(i - 1).ok_or("joint")) };
            DriverSpec { id: i as u8, address: *a, channels }
        })
        .collect();
    let mut t = ok(UdpTransport::new(
        ok("127.0.0.1:0".parse()),
        &layout,
        MAX_ARM,
        Duration::from_millis(50),
        Duration::from_millis(20),
        0.002,
        Some(KEY),
    ));
    let to = t.local_addr().unwrap_or_else(|| panic!("no address"));
    let mut frame = SensorFrame { n_arm: MAX_ARM as u32, ..SensorFrame::default() };
    let mut buf = [0u8; MAX_DATAGRAM];
    let mut command = ActuatorCommand::default();
    let (mut read_allocs, mut write_allocs, mut frames) = (0, 0, 0);
    for seq in 1..=300u64 {
        frame.t = seq as f64 * 0.002;
        frame.lean = [1e-3 * (seq as f64).sin(), 0.0];
        // Every fifth period the last joint board is silent: a loss, its values kept.
        for (i, ((s, _), spec)) in boards.iter().zip(&layout).enumerate() {
            if i == 14 && seq % 5 == 0 {
                continue;
            }
            let h = Header { driver: spec.id, channels: spec.channels, epoch: 1, seq, ..Header::default() };
            let n = encode_sensors(&h, &frame, Some(&KEY), &mut buf);
            ok(s.send_to(buf.get(..n).unwrap_or_default(), to));
        }
        let (a, read) = allocations_during(|| t.read());
        read_allocs += a;
        frames += u64::from(read.is_ok());
        command.drive = [frame.lean[0], 0.0];
        let (a, written) = allocations_during(|| t.write(&command));
        write_allocs += a;
        ok(written);
    }
    assert!(frames >= 290, "{frames} of 300 periods assembled");
    assert!(t.drivers().links.get(14).is_some_and(|l| l.lost >= 60), "the silent board's losses are counted");
    assert_eq!((read_allocs, write_allocs), (0, 0), "allocations in read / write over 300 periods");
}
