//! Delta coding on the relay leg (server → receivers), against baselines the receivers have
//! acknowledged.
//!
//! Senders send self-contained packets. The server keeps each sender's recent poses by
//! sequence; each receiver acknowledges, in small ack datagrams, the latest *anchor* it has
//! decoded from each sender — a sequence that is a multiple of [`ANCHOR_EVERY`] — so that
//! receivers share baselines and the server codes each delta once for all of them. The server then relays a sender's new pose as a delta against
//! the pose that receiver acknowledged, when it still holds it and the delta is the shorter,
//! else as the full packet. A lost ack only makes the baseline older; a baseline the server
//! no longer holds means a full packet. Receivers keep their recent poses of each sender, the
//! ones used as baselines kept longest, so every delta the server makes can be decoded.
//!
//! Ack datagram: `"AK"` (u16 0x414B), version u8 = 1, count u8, then `count` ×
//! (sender id u16, sequence u16), big-endian.

use crate::codec::{PosePacket, QuantPose, decode};
use crate::error::DecodeError;
use std::sync::Arc;

/// First two bytes of an ack datagram (pose packets start with `codec::MAGIC`, 0x5650).
pub const ACK_MAGIC: u16 = 0x414B;
/// Version of the ack format.
pub const ACK_VERSION: u8 = 1;
/// Most acknowledgements in one datagram.
pub const MAX_ACKS: usize = 255;
/// Poses of one sender kept as possible baselines (server and receivers alike).
pub const HISTORY: usize = 64;
/// Receivers acknowledge only sequences that are multiples of this (the anchors).
pub const ANCHOR_EVERY: u16 = 8;
/// Anchors of one sender a receiver keeps: twice as many as the server's [`HISTORY`] spans,
/// so every anchor the server can still code a delta against is held.
pub const RECEIVER_ANCHORS: usize = 2 * HISTORY / ANCHOR_EVERY as usize;

/// Whether sequence `seq` is an anchor (receivers acknowledge only these).
pub fn is_anchor(seq: u16) -> bool {
    seq.is_multiple_of(ANCHOR_EVERY)
}

/// Whether `bytes` is an ack datagram (by its magic; the rest is checked by [`decode_acks`]).
pub fn is_ack(bytes: &[u8]) -> bool {
    bytes.len() >= 2 && bytes[..2] == ACK_MAGIC.to_be_bytes()
}

/// An ack datagram for `(sender, sequence)` pairs (at most [`MAX_ACKS`]; the rest dropped).
pub fn encode_acks(acks: &[(u16, u16)]) -> Vec<u8> {
    let n = acks.len().min(MAX_ACKS);
    let mut out = Vec::with_capacity(4 + 4 * n);
    out.extend(ACK_MAGIC.to_be_bytes());
    out.push(ACK_VERSION);
    out.push(n as u8);
    for &(s, q) in &acks[..n] {
        out.extend(s.to_be_bytes());
        out.extend(q.to_be_bytes());
    }
    out
}

/// The `(sender, sequence)` pairs of an ack datagram; `None` when it is malformed (wrong
/// magic or version, a count that does not match the length).
pub fn decode_acks(bytes: &[u8]) -> Option<Vec<(u16, u16)>> {
    if !is_ack(bytes) || bytes.len() < 4 || bytes[2] != ACK_VERSION {
        return None;
    }
    let n = bytes[3] as usize;
    if bytes.len() != 4 + 4 * n {
        return None;
    }
    Some(
        bytes[4..]
            .chunks_exact(4)
            .map(|c| (u16::from_be_bytes([c[0], c[1]]), u16::from_be_bytes([c[2], c[3]])))
            .collect(),
    )
}

/// A receiver's acknowledgements not yet sent: the latest anchor decoded from each sender,
/// sent as one ack datagram at most every `interval`.
#[derive(Debug)]
pub struct AckQueue {
    pending: std::collections::BTreeMap<u16, u16>,
    flushed: std::time::Instant,
    interval: std::time::Duration,
}

impl AckQueue {
    /// An empty queue flushing at most every `interval`.
    pub fn new(interval: std::time::Duration) -> Self {
        AckQueue { pending: Default::default(), flushed: std::time::Instant::now(), interval }
    }

    /// Notes that `seq` from `sender` was decoded; only anchors are acknowledged (see
    /// [`is_anchor`]), so that receivers share baselines.
    pub fn heard(&mut self, sender: u16, seq: u16) {
        if is_anchor(seq) {
            self.pending.insert(sender, seq);
        }
    }

    /// The ack datagram to send now, if anything is pending and the interval has passed.
    pub fn due(&mut self) -> Option<Vec<u8>> {
        if self.pending.is_empty() || self.flushed.elapsed() < self.interval {
            return None;
        }
        self.flushed = std::time::Instant::now();
        let acks: Vec<(u16, u16)> = std::mem::take(&mut self.pending).into_iter().collect();
        Some(encode_acks(&acks))
    }
}

/// Recent poses of one sender by sequence, with least-recently-used eviction: each entry
/// carries the tick of its last insert or use, so a lookup marks it used without moving
/// anything (this runs for every relayed pose a receiver decodes). The sequences are kept
/// apart from the poses so that the search runs over one short array.
///
/// The server keeps every pose of a sender ([`Baselines::default`], [`HISTORY`] of them);
/// a receiver only the anchors ([`Baselines::anchors`]): those are all it acknowledges, so
/// all the server codes deltas against. (A receiver in a 100-person room decodes 6,000
/// poses a second; keeping each as a baseline was most of its work.)
#[derive(Debug, Clone)]
pub struct Baselines {
    /// Most entries held.
    capacity: usize,
    /// Whether only anchors are kept.
    anchors_only: bool,
    /// Sequence of each entry.
    seqs: Vec<u16>,
    /// Tick of each entry's last insert or use.
    used: Vec<u64>,
    /// (sender time, pose) of each entry.
    poses: Vec<(u32, Arc<QuantPose>)>,
    clock: u64,
    /// Index of the most recently inserted or used entry.
    newest: usize,
}

impl Default for Baselines {
    fn default() -> Self {
        Baselines {
            capacity: HISTORY,
            anchors_only: false,
            seqs: Vec::new(),
            used: Vec::new(),
            poses: Vec::new(),
            clock: 0,
            newest: 0,
        }
    }
}

impl Baselines {
    /// A receiver's baselines of one sender: the last [`RECEIVER_ANCHORS`] anchors it
    /// decoded (the ones used kept longest); other poses are not kept.
    pub fn anchors() -> Self {
        Baselines { capacity: RECEIVER_ANCHORS, anchors_only: true, ..Default::default() }
    }

    /// Whether a pose of sequence `seq` would be kept by [`Baselines::keep`].
    pub fn wants(&self, seq: u16) -> bool {
        !self.anchors_only || is_anchor(seq)
    }

    /// [`Baselines::insert`] when the pose is one these baselines keep (see
    /// [`Baselines::wants`]); the pose is made only then.
    pub fn keep(&mut self, seq: u16, ts: u32, pose: impl FnOnce() -> QuantPose) {
        if self.wants(seq) {
            self.insert(seq, ts, Arc::new(pose()));
        }
    }

    fn tick(&mut self) -> u64 {
        self.clock += 1;
        self.clock
    }

    fn find(&self, seq: u16) -> Option<usize> {
        self.seqs.iter().position(|&s| s == seq)
    }

    /// Keeps `pose` (sequence `seq`, sender time `ts`) as the most recent, dropping the least
    /// recently used beyond the capacity ([`HISTORY`], or [`RECEIVER_ANCHORS`]).
    pub fn insert(&mut self, seq: u16, ts: u32, pose: Arc<QuantPose>) {
        let now = self.tick();
        let i = match self.find(seq) {
            Some(i) => i,
            None if self.seqs.len() < self.capacity.max(1) => {
                self.seqs.push(seq);
                self.used.push(now);
                self.poses.push((ts, pose.clone()));
                self.seqs.len() - 1
            }
            None => (0..self.used.len()).min_by_key(|&i| self.used[i]).unwrap_or(0),
        };
        self.seqs[i] = seq;
        self.used[i] = now;
        self.poses[i] = (ts, pose);
        self.newest = i;
    }

    /// The pose of sequence `seq`, marked as used (kept longest).
    pub fn take(&mut self, seq: u16) -> Option<Arc<QuantPose>> {
        let now = self.tick();
        let i = self.find(seq)?;
        self.used[i] = now;
        self.newest = i;
        Some(self.poses[i].1.clone())
    }

    /// The pose of sequence `seq`, if held.
    pub fn get(&self, seq: u16) -> Option<&Arc<QuantPose>> {
        self.find(seq).map(|i| &self.poses[i].1)
    }

    /// The most recently inserted or used pose: (sequence, sender time, pose). On the server,
    /// which only inserts, the sender's latest.
    pub fn last(&self) -> Option<(u16, u32, &Arc<QuantPose>)> {
        let (t, p) = self.poses.get(self.newest)?;
        Some((self.seqs[self.newest], *t, p))
    }

    /// How many poses are held.
    pub fn len(&self) -> usize {
        self.seqs.len()
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.seqs.is_empty()
    }
}

/// Decodes a relayed packet, full or delta, with the receiver's `baselines` of its sender,
/// and keeps the result as a baseline where they keep it (see [`Baselines::anchors`]). A
/// delta against a pose not held is [`DecodeError::MissingBaseline`].
pub fn decode_relayed(packet: &[u8], baselines: &mut Baselines) -> Result<PosePacket, DecodeError> {
    let p = match decode(packet, None) {
        Err(DecodeError::MissingBaseline { wanted, .. }) => {
            let Some(base) = baselines.take(wanted) else {
                return Err(DecodeError::MissingBaseline { wanted, held: None });
            };
            decode(packet, Some((wanted, &base)))?
        }
        other => other?,
    };
    baselines.keep(p.sequence, p.timestamp_ms, || p.pose.clone());
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{encode_delta, encode_full};
    use glam::{Quat, Vec3};
    use vistel_humanoid::BONE_COUNT;

    fn pose(k: f32) -> QuantPose {
        let mut rots = [Quat::IDENTITY; BONE_COUNT];
        rots[7] = Quat::from_rotation_x(0.01 * k);
        QuantPose::new(Vec3::new(0.001 * k, 1.0, 0.0), Quat::IDENTITY, &rots, &[])
    }

    #[test]
    fn acks_round_trip_and_bad_ones_are_refused() {
        let acks = vec![(1, 7), (65535, 0), (3, 65535)];
        let bytes = encode_acks(&acks);
        assert!(is_ack(&bytes));
        assert_eq!(decode_acks(&bytes), Some(acks));
        assert_eq!(decode_acks(&encode_acks(&[])), Some(vec![]));
        assert_eq!(decode_acks(&encode_acks(&vec![(1, 1); 400])).map(|a| a.len()), Some(MAX_ACKS));
        let good = encode_acks(&[(1, 2)]);
        for bad in [&good[..3], &good[..7], &[&good[..], &[0][..]].concat()[..], b"AK\x02\x00", b"VP\x01\x00"] {
            assert_eq!(decode_acks(bad), None, "{bad:?}");
        }
        // Pose packets are never taken for acks.
        assert!(!is_ack(&encode_full(0, 0, &pose(0.0))));
    }

    #[test]
    fn deltas_decode_against_the_baselines_held_and_the_used_ones_stay() {
        let mut b = Baselines::default();
        let first = decode_relayed(&encode_full(1, 10, &pose(1.0)), &mut b).expect("full");
        assert_eq!(first.pose, pose(1.0));
        // Many deltas, all against sequence 1 (as when the receiver's acks are lost): 1 is
        // used each time, so it is never dropped although more than HISTORY poses arrive.
        for s in 2..(HISTORY as u16 + 20) {
            let pkt = encode_delta(s, 10 * s as u32, 1, &pose(1.0), &pose(s as f32));
            let p = decode_relayed(&pkt, &mut b).expect("delta");
            assert_eq!((p.sequence, p.baseline, &p.pose), (s, Some(1), &pose(s as f32)));
        }
        assert_eq!(b.len(), HISTORY);
        assert!(b.get(1).is_some() && b.get(2).is_none());
        // A delta against a pose not held is refused, not guessed.
        let orphan = encode_delta(900, 0, 2, &pose(2.0), &pose(3.0));
        assert!(matches!(decode_relayed(&orphan, &mut b), Err(DecodeError::MissingBaseline { wanted: 2, .. })));
    }

    #[test]
    fn a_receiver_keeps_only_anchors_and_the_one_in_use_stays() {
        let mut b = Baselines::anchors();
        let a = ANCHOR_EVERY;
        decode_relayed(&encode_full(a, 10, &pose(1.0)), &mut b).expect("full");
        // Many poses against anchor `a` (the receiver's acks lost): each decodes, the
        // non-anchors are not kept, the anchors are, up to RECEIVER_ANCHORS, and `a` stays
        // because it is used each time.
        let last = a + (RECEIVER_ANCHORS as u16 + 4) * a;
        for s in a + 1..=last {
            let pkt = encode_delta(s, 10 * s as u32, a, &pose(1.0), &pose(s as f32));
            let p = decode_relayed(&pkt, &mut b).expect("delta");
            assert_eq!((p.sequence, p.baseline, &p.pose), (s, Some(a), &pose(s as f32)));
            assert!(b.get(s).is_some() == is_anchor(s), "{s}");
        }
        assert_eq!(b.len(), RECEIVER_ANCHORS);
        assert!(b.get(a).is_some() && b.get(last).is_some() && b.get(2 * a).is_none());
        // A delta against an anchor this receiver held decodes; against a non-anchor it is
        // refused (the server never codes one: receivers acknowledge anchors only).
        let pkt = encode_delta(last + 1, 0, last, &pose(last as f32), &pose(0.5));
        assert_eq!(decode_relayed(&pkt, &mut b).expect("delta").pose, pose(0.5));
        let pkt = encode_delta(last + 2, 0, last + 1, &pose(0.5), &pose(0.7));
        assert!(matches!(decode_relayed(&pkt, &mut b), Err(DecodeError::MissingBaseline { .. })));
    }
}
