//! # vistel-net — skeleton streaming
//!
//! The pose wire format (version 1, `docs/protocol.md`): smallest-three quaternions at 12
//! bits per component, fixed-point root position, identity joints as mask bits, and delta
//! packets against an acknowledged baseline; the receiving jitter buffer; and the VMC
//! receiver (OSC over UDP from trackers such as VSeeFace). QUIC transport, the room server
//! and tokens build on them.

pub mod bits;
pub mod codec;
pub mod error;
pub mod jitter;
pub mod osc;
pub mod probe;
pub mod relay;
pub mod token;
pub mod transport;
pub mod vmc;

pub use codec::{
    Header, MAGIC, MAX_PACKET, PosePacket, QuantPose, QuantQuat, VERSION, decode, encode_delta, encode_full,
    peek_header,
};
pub use error::{DecodeError, DecodeResult};
pub use jitter::{ClockOffset, JitterBuffer, JitterConfig, PoseSample, SampleKind};
pub use probe::{Heard, Probe};
pub use token::{Grant, TokenError};
pub use transport::{
    Arrival, Client, Control, LinkStats, MAX_AVATAR, NetError, PING_INTERVAL, RoomServer, RoomView, ServerConfig,
    ServerStats, Session, SessionState, client_endpoint,
};
pub use vmc::{VmcReceiver, VmcState};
