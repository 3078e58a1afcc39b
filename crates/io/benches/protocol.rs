//! The per-period cost of protocol v3 (`crates/io/PROTOCOL.md`) on the daemon's side for the
//! robot's 15 boards (the base and one board per SENSO-Joint), with and without the frames'
//! authentication tags: 15 sensor frames opened (length, CRC, tag) and read into the assembled
//! frame, and 15 commands encoded (tag, CRC). The socket calls around them are the kernel's and
//! not counted. Run with `cargo bench -p ballbot-io --bench protocol`.

use std::hint::black_box;

use ballbot_io::auth::LinkKey;
use ballbot_io::udp::{encode_command, encode_sensors, open, ChannelSet, Header, Kind, MAX_DATAGRAM};
use ballbot_io::{ActuatorCommand, SensorFrame, MAX_ARM};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

/// The robot's layout: the base board and one board per arm joint.
fn layout() -> Vec<ChannelSet> {
    std::iter::once(ChannelSet::BASE).chain((0..MAX_ARM).filter_map(ChannelSet::joint)).collect()
}

fn header(driver: usize, channels: ChannelSet, seq: u64) -> Header {
    Header { driver: driver as u8, channels, epoch: 7, seq, ..Header::default() }
}

fn period(c: &mut Criterion) {
    let key = LinkKey::from_bytes(*b"bench link key!!");
    let boards = layout();
    let mut frame = SensorFrame { n_arm: MAX_ARM as u32, lean: [0.01, -0.02], ..SensorFrame::default() };
    frame.arm_position = [0.3; MAX_ARM];
    let command = ActuatorCommand { drive: [1.0, -2.0], arm: [0.5; MAX_ARM], ..ActuatorCommand::default() };
    let mut group = c.benchmark_group("protocol_period_15_boards");
    for (name, key) in [("untagged", None), ("tagged", Some(&key))] {
        let datagrams: Vec<Vec<u8>> = boards
            .iter()
            .enumerate()
            .map(|(i, ch)| {
                let mut buf = [0u8; MAX_DATAGRAM];
                let n = encode_sensors(&header(i, *ch, 1), &frame, key, &mut buf);
                buf[..n].to_vec()
            })
            .collect();
        let bytes: usize = datagrams.iter().map(Vec::len).sum();
        let mut out = [0u8; MAX_DATAGRAM];
        let mut assembled = SensorFrame::default();
        group.bench_function(BenchmarkId::new("open_15_sensor_frames", format!("{name}_{bytes}B")), |b| {
            b.iter(|| {
                for d in &datagrams {
                    if let Ok(f) = open(black_box(d), Kind::Sensors, key) {
                        f.sensors_into(&mut assembled);
                    }
                }
                black_box(&assembled);
            })
        });
        let command_bytes: usize = boards.iter().map(|ch| ch.command_frame_len(key.is_some())).sum();
        group.bench_function(BenchmarkId::new("encode_15_commands", format!("{name}_{command_bytes}B")), |b| {
            b.iter(|| {
                let mut n = 0;
                for (i, ch) in boards.iter().enumerate() {
                    n += encode_command(&header(i, *ch, 2), black_box(&command), key, &mut out);
                }
                black_box(n)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, period);
criterion_main!(benches);
