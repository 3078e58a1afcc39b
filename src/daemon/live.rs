//! The live view: the Foxglove SDK's WebSocket server, fed by the log writer thread (never the
//! control thread) with the bytes it writes to the MCAP log, on the same channels. Each client
//! is its own sink with a bounded backlog that drops its oldest messages, so a slow or absent
//! client never holds the writer, and the control thread only ever pushes to its ring.
//!
//! The robot's frame tree ([`FrameTree`]) is the forward kinematics of the measured
//! configuration, one transform per URDF joint (parent link to child link), as
//! `foxglove.FrameTransforms`; with the URDF on `/robot_description`, Foxglove's 3D panel shows
//! the robot moving.

use std::net::SocketAddr;
use std::sync::Arc;

use ballbot_model::ballbot::{ARM0, BALL_X, BALL_Y, LEAN_X, LEAN_Y, MAX_NV, YAW};
use ballbot_model::{Data, Model};
use foxglove::messages::{FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, WebSocketServer, WebSocketServerHandle};
use nalgebra::{Rotation3, UnitQuaternion};

use super::core::Record;

/// Messages each client's backlog holds before its oldest are dropped: about 0.2 s of the
/// log's channels at 500 Hz.
pub const CLIENT_BACKLOG: usize = 1024;

/// A channel as both outputs declare it.
pub struct Topic {
    pub topic: &'static str,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema: Vec<u8>,
    pub message_encoding: String,
}

impl Topic {
    /// The channel of a JSON message ([`crate::messages::Message`]).
    pub fn json<T: crate::messages::Message>() -> Topic {
        Topic {
            topic: T::TOPIC,
            schema_name: T::SCHEMA.to_owned(),
            schema_encoding: "jsonschema".into(),
            schema: crate::messages::json_schema::<T>(),
            message_encoding: "json".into(),
        }
    }

    /// The channel of one of the SDK's well-known messages (protobuf).
    pub fn foxglove<T: foxglove::Encode>(topic: &'static str) -> Topic {
        let (schema_name, schema_encoding, schema) =
            T::get_schema().map_or_else(Default::default, |s| (s.name, s.encoding, s.data.into_owned()));
        Topic { topic, schema_name, schema_encoding, schema, message_encoding: T::get_message_encoding() }
    }
}

/// The server and its channels, in the order of the topics it was started with.
pub struct Live {
    server: WebSocketServerHandle,
    channels: Vec<Arc<RawChannel>>,
    /// Keeps the channels attached while the server runs.
    _context: Arc<Context>,
}

impl Live {
    /// Serve `topics` on `listen` (`host:port`; port 0 picks a free one).
    pub fn start(listen: &str, topics: &[Topic]) -> Result<Live, String> {
        let addr: SocketAddr = listen.parse().map_err(|e| format!("foxglove.listen {listen:?}: {e}"))?;
        let context = Context::new();
        let mut channels = Vec::with_capacity(topics.len());
        for t in topics {
            let schema = foxglove::Schema::new(t.schema_name.clone(), t.schema_encoding.clone(), t.schema.clone());
            let channel = ChannelBuilder::new(t.topic)
                .context(&context)
                .message_encoding(t.message_encoding.clone())
                .schema(schema)
                .build_raw()
                .map_err(|e| format!("channel {}: {e}", t.topic))?;
            channels.push(channel);
        }
        let server = WebSocketServer::new()
            .name("ballbotd")
            .bind(addr.ip().to_string(), addr.port())
            .context(&context)
            .message_backlog_size(CLIENT_BACKLOG)
            .start_blocking()
            .map_err(|e| format!("cannot serve Foxglove on {listen}: {e}"))?;
        Ok(Live { server, channels, _context: context })
    }

    /// The address clients connect to.
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// Send `message` on the `topic`-th channel to every subscribed client, at `time_ns`.
    pub fn send(&self, topic: usize, time_ns: u64, message: &[u8]) {
        if let Some(c) = self.channels.get(topic) {
            c.log_with_meta(message, PartialMetadata::with_log_time(time_ns));
        }
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.client_count()
    }

    pub fn stop(self) {
        self.server.stop().wait_blocking();
    }
}

/// One URDF joint: its parent and child links' frames.
struct Edge {
    parent: String,
    child: String,
    parent_frame: usize,
    child_frame: usize,
}

/// The robot's frame tree from the forward kinematics of a tick's measured configuration.
pub struct FrameTree {
    model: Model,
    data: Data,
    edges: Vec<Edge>,
    q: Vec<f64>,
}

impl FrameTree {
    /// The tree of `urdf`, which `model` was built from.
    pub fn new(urdf: &str, model: Model) -> Result<FrameTree, String> {
        let robot = urdf_rs::read_from_string(urdf).map_err(|e| e.to_string())?;
        let frame = |name: &str| model.frame_id(name).ok_or_else(|| format!("link {name} not in the model"));
        let mut edges = Vec::with_capacity(robot.joints.len());
        for j in &robot.joints {
            let (parent, child) = (j.parent.link.clone(), j.child.link.clone());
            edges.push(Edge { parent_frame: frame(&parent)?, child_frame: frame(&child)?, parent, child });
        }
        let q = vec![0.0; model.nq().min(MAX_NV)];
        Ok(FrameTree { data: Data::new(&model), model, edges, q })
    }

    /// The configuration `q = [ball x, ball y, lean x, lean y, yaw, arms]` (eq. 5.3) of `r`:
    /// the estimated ball position and the measured lean, yaw and arm joints.
    pub fn configuration(r: &Record, q: &mut [f64]) {
        let f = &r.frame;
        for (i, x) in [(BALL_X, r.ball[0]), (BALL_Y, r.ball[1]), (LEAN_X, f.lean[0]), (LEAN_Y, f.lean[1]), (YAW, f.yaw)]
        {
            if let Some(slot) = q.get_mut(i) {
                *slot = x;
            }
        }
        for (slot, x) in q.iter_mut().skip(ARM0).zip(f.arm_position.iter()) {
            *slot = *x;
        }
    }

    /// Every joint's transform, parent link to child link, at `r`'s configuration.
    pub fn transforms(&mut self, r: &Record, time_ns: u64) -> Result<FrameTransforms, String> {
        FrameTree::configuration(r, &mut self.q);
        self.model.forward_kinematics(&mut self.data, &self.q).map_err(|e| e.to_string())?;
        let timestamp = Some(Timestamp::new((time_ns / 1_000_000_000) as u32, (time_ns % 1_000_000_000) as u32));
        let mut transforms = Vec::with_capacity(self.edges.len());
        for e in &self.edges {
            let (Some(p), Some(c)) =
                (self.data.frame_placement(e.parent_frame), self.data.frame_placement(e.child_frame))
            else {
                return Err(format!("no placement of {} or {}", e.parent, e.child));
            };
            let x = p.inverse().compose(c);
            let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(x.rot));
            transforms.push(FrameTransform {
                timestamp,
                parent_frame_id: e.parent.clone(),
                child_frame_id: e.child.clone(),
                translation: Some(Vector3 { x: x.trans.x, y: x.trans.y, z: x.trans.z }),
                rotation: Some(Quaternion { x: r.i, y: r.j, z: r.k, w: r.w }),
            });
        }
        Ok(FrameTransforms { transforms })
    }
}
