//! A participant for load tests: it joins a room like a [`crate::Client`] (QUIC, TLS with
//! the pinned certificate, the room token), sends poses, receives every relayed datagram
//! and acknowledges the anchors it hears — so the server does exactly the work it does for
//! a real participant — but reads only each pose's [`Header`] (sequence and sender time),
//! not the pose. A load test simulating a hundred participants on the server's own machine
//! measures the relay, not a hundred pose decoders sharing its cores; real participants
//! each decode on their own machine.

use crate::codec::{Header, peek_header};
use crate::relay::AckQueue;
use crate::transport::{ACK_INTERVAL, NetError, handshake, read_control, relayed_packets};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;

/// One relayed pose as a [`Probe`] heard it.
#[derive(Debug, Clone, Copy)]
pub struct Heard {
    /// Sender's participant id (stamped by the server).
    pub sender: u16,
    /// The pose packet's header.
    pub header: Header,
    /// Bytes the packet took on the wire.
    pub wire_bytes: usize,
    /// When its datagram arrived.
    pub at: Instant,
}

type Feed = Arc<std::sync::Mutex<Option<tokio::sync::mpsc::UnboundedSender<Heard>>>>;

/// A joined load-test participant (see the module documentation).
pub struct Probe {
    /// Our id in the room.
    pub id: u16,
    conn: quinn::Connection,
    feed: Feed,
    /// Relayed packets whose header did not read, and datagrams cut short.
    malformed: Arc<std::sync::atomic::AtomicU64>,
}

impl Probe {
    /// Joins `room` on `server` over `endpoint` (which many probes may share).
    pub async fn join_via(
        endpoint: &quinn::Endpoint,
        server: SocketAddr,
        fingerprint: &str,
        room: &str,
        token: &str,
    ) -> Result<Probe, NetError> {
        let joined = handshake(endpoint, server, fingerprint, room, token).await?;
        let (conn, send, mut recv) = (joined.conn, joined.send, joined.recv);
        // Control messages (membership, pings) are read and dropped, so the server's
        // writes never stall on a full stream; the send half is held until we go (closing
        // it tells the server we left).
        tokio::spawn(async move {
            let _keep = send;
            while read_control(&mut recv).await.is_ok() {}
        });
        let feed: Feed = Arc::default();
        let malformed = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let (c, f, bad) = (conn.clone(), feed.clone(), malformed.clone());
        tokio::spawn(async move {
            let mut acks = AckQueue::new(ACK_INTERVAL);
            while let Ok(d) = c.read_datagram().await {
                let at = Instant::now();
                let tx = f.lock().ok().and_then(|g| g.clone());
                for packet in relayed_packets(&d) {
                    let Ok((sender, wire)) = packet else {
                        bad.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        break;
                    };
                    let Ok(header) = peek_header(wire) else {
                        bad.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        continue;
                    };
                    acks.heard(sender, header.sequence);
                    if let Some(tx) = &tx {
                        let _ = tx.send(Heard { sender, header, wire_bytes: wire.len(), at });
                    }
                }
                if let Some(datagram) = acks.due() {
                    let _ = c.send_datagram(datagram.into());
                }
            }
        });
        Ok(Probe { id: joined.id, conn, feed, malformed })
    }

    /// Sends a pose packet (unreliable datagram).
    pub fn send_pose(&self, packet: &[u8]) -> Result<(), NetError> {
        self.conn.send_datagram(packet.to_vec().into()).map_err(|e| NetError::Connection(e.to_string()))
    }

    /// Every relayed pose heard from now on (one subscriber; a new call replaces it).
    pub fn subscribe(&self) -> tokio::sync::mpsc::UnboundedReceiver<Heard> {
        let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
        if let Ok(mut g) = self.feed.lock() {
            *g = Some(tx);
        }
        rx
    }

    /// Relayed packets whose header did not read, and datagrams cut short, so far.
    pub fn malformed(&self) -> u64 {
        self.malformed.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Leaves the room.
    pub fn leave(&self) {
        self.conn.close(0u32.into(), b"bye");
    }
}
