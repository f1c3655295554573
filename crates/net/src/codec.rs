//! The pose wire format, version 1 (documented in `docs/protocol.md`).
//!
//! A pose is the root position (fixed point, 0.5 mm), the root orientation and one local
//! rotation per canonical bone, quantized "smallest three": the largest quaternion component
//! is dropped (2 bits say which; the quaternion is negated so it is positive) and the other
//! three, each within ±1/√2, take 12 bits with zero exactly representable (worst-case
//! rotation error 0.07°; 11 bits would allow 0.14°). Joints at the
//! identity are sent as a bit in a mask. A delta packet codes each changed quantized value
//! as a signed exponential-Golomb difference against a baseline the receiver acknowledged.

use crate::bits::{BitReader, BitWriter};
use crate::error::{DecodeError, DecodeResult};
use glam::{Quat, Vec3};
use vistel_humanoid::BONE_COUNT;

/// `"VP"`: the first two bytes of every pose packet.
pub const MAGIC: u16 = 0x5650;
/// The wire version this build writes and reads.
pub const VERSION: u8 = 1;
/// Largest packet the decoder accepts (one QUIC datagram).
pub const MAX_PACKET: usize = 1200;
/// Bits per quaternion component.
pub const QUAT_BITS: u32 = 12;
/// Quantization half-range: components in `[-HALF, HALF]` steps map to ±1/√2.
const HALF: i32 = (1 << (QUAT_BITS - 1)) - 1; // 2047: zero is exact
/// Root position unit in metres.
pub const POSITION_UNIT: f32 = 0.0005;
/// Bits per root position coordinate (two's complement).
const POSITION_BITS: u32 = 20;
/// Most expression weights per packet.
pub const MAX_EXPRESSIONS: usize = 63;
const GOLOMB_ROT: u32 = 2;
const GOLOMB_POS: u32 = 4;

/// A quantized unit quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct QuantQuat {
    /// Which component (x, y, z, w) was dropped.
    pub largest: u8,
    /// The other three in order, each in `[-2047, 2047]`.
    pub c: [i16; 3],
}

impl QuantQuat {
    /// Quantizes `q` (normalised first; a NaN or zero quaternion becomes the identity).
    pub fn new(q: Quat) -> Self {
        let q = if q.is_finite() && q.length_squared() > 1e-12 { q.normalize() } else { Quat::IDENTITY };
        let a = q.to_array();
        let largest = (0..4).max_by(|&i, &j| a[i].abs().total_cmp(&a[j].abs())).unwrap_or(3);
        let sign = if a[largest] < 0.0 { -1.0 } else { 1.0 };
        let mut c = [0i16; 3];
        let mut k = 0;
        for (i, v) in a.iter().enumerate() {
            if i != largest {
                let s = (v * sign * std::f32::consts::SQRT_2).clamp(-1.0, 1.0);
                c[k] = (s * HALF as f32).round() as i16;
                k += 1;
            }
        }
        QuantQuat { largest: largest as u8, c }
    }

    /// The quaternion it stands for.
    pub fn to_quat(self) -> Quat {
        let f = |v: i16| v as f32 / HALF as f32 / std::f32::consts::SQRT_2;
        let small = [f(self.c[0]), f(self.c[1]), f(self.c[2])];
        let rest = (1.0 - small.iter().map(|v| v * v).sum::<f32>()).max(0.0).sqrt();
        let mut a = [0.0f32; 4];
        let mut k = 0;
        for (i, slot) in a.iter_mut().enumerate() {
            if i == self.largest as usize {
                *slot = rest;
            } else {
                *slot = small[k];
                k += 1;
            }
        }
        Quat::from_array(a).normalize()
    }

    fn identity() -> Self {
        QuantQuat::new(Quat::IDENTITY)
    }

    fn write(&self, w: &mut BitWriter) {
        w.write(self.largest as u32, 2);
        for v in self.c {
            w.write((v as i32 + HALF) as u32, QUAT_BITS);
        }
    }

    fn read(r: &mut BitReader<'_>) -> DecodeResult<Self> {
        let largest = r.read(2)? as u8;
        let mut c = [0i16; 3];
        for v in &mut c {
            let raw = r.read(QUAT_BITS)? as i32 - HALF;
            if raw.abs() > HALF {
                return Err(DecodeError::Malformed { what: "quaternion component out of range", at_bit: r.position() });
            }
            *v = raw as i16;
        }
        let q = QuantQuat { largest, c };
        q.check(r.position())?;
        Ok(q)
    }

    fn check(&self, at_bit: usize) -> DecodeResult<()> {
        let s: f32 = self.c.iter().map(|&v| (v as f32 / HALF as f32).powi(2) * 0.5).sum();
        if s > 1.0 + 1e-3 {
            return Err(DecodeError::Malformed { what: "quaternion components exceed unit length", at_bit });
        }
        Ok(())
    }
}

/// A pose as it goes on the wire: root transform, local rotations per canonical bone
/// (`None` is the identity), expression weights.
#[derive(Debug, Clone, PartialEq)]
pub struct QuantPose {
    /// Root position in [`POSITION_UNIT`]s.
    pub root: [i32; 3],
    /// Root orientation.
    pub root_rotation: QuantQuat,
    /// Local rotation of each canonical bone; `None` at the identity.
    pub joints: [Option<QuantQuat>; BONE_COUNT],
    /// Expression weights: (expression id, weight quantized to 0–255).
    pub expressions: Vec<(u8, u8)>,
}

impl QuantPose {
    /// Quantizes a pose. Positions beyond ±262 m are clamped; NaN becomes 0.
    pub fn new(
        root_position: Vec3,
        root_rotation: Quat,
        rotations: &[Quat; BONE_COUNT],
        expressions: &[(u8, f32)],
    ) -> Self {
        let lim = (1 << (POSITION_BITS - 1)) - 1;
        let fix = |v: f32| if v.is_finite() { ((v / POSITION_UNIT).round() as i64).clamp(-lim, lim) as i32 } else { 0 };
        let id = QuantQuat::identity();
        let joints = std::array::from_fn(|i| Some(QuantQuat::new(rotations[i])).filter(|q| *q != id));
        let expressions = expressions
            .iter()
            .take(MAX_EXPRESSIONS)
            .map(|&(k, v)| (k, if v.is_finite() { (v.clamp(0.0, 1.0) * 255.0).round() as u8 } else { 0 }))
            .collect();
        QuantPose {
            root: root_position.to_array().map(fix),
            root_rotation: QuantQuat::new(root_rotation),
            joints,
            expressions,
        }
    }

    /// Root position in metres.
    pub fn root_position(&self) -> Vec3 {
        Vec3::from_array(self.root.map(|v| v as f32 * POSITION_UNIT))
    }

    /// Local rotations (identity where absent).
    pub fn rotations(&self) -> [Quat; BONE_COUNT] {
        std::array::from_fn(|i| self.joints[i].map_or(Quat::IDENTITY, QuantQuat::to_quat))
    }

    /// Expression weights in `[0, 1]`.
    pub fn expression_weights(&self) -> Vec<(u8, f32)> {
        self.expressions.iter().map(|&(k, v)| (k, v as f32 / 255.0)).collect()
    }
}

/// A decoded packet.
#[derive(Debug, Clone, PartialEq)]
pub struct PosePacket {
    /// Sender's sequence number (wrapping).
    pub sequence: u16,
    /// Sender's clock, milliseconds (wrapping).
    pub timestamp_ms: u32,
    /// For a delta: the baseline sequence it was coded against.
    pub baseline: Option<u16>,
    /// The pose.
    pub pose: QuantPose,
}

/// The fixed start of every pose packet, readable without the pose (or a baseline).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Whether the packet is a delta (against a baseline) rather than self-contained.
    pub delta: bool,
    /// Sender's sequence number (wrapping).
    pub sequence: u16,
    /// Sender's clock, milliseconds (wrapping).
    pub timestamp_ms: u32,
}

/// Reads a packet's [`Header`] only (74 bits): magic, version and kind checked, the pose not
/// decoded. What a participant that needs arrival times but not poses reads (the load
/// test's simulated participants).
pub fn peek_header(bytes: &[u8]) -> DecodeResult<Header> {
    read_header(&mut BitReader::new(bytes), bytes.len())
}

/// Reads the [`Header`] of a packet of `len` bytes from the start of `r`.
fn read_header(r: &mut BitReader<'_>, len: usize) -> DecodeResult<Header> {
    if len > MAX_PACKET {
        return Err(DecodeError::TooLarge(len));
    }
    let magic = r.read(16)? as u16;
    if magic != MAGIC {
        return Err(DecodeError::BadMagic(magic));
    }
    let version = r.read(8)? as u8;
    if version != VERSION {
        return Err(DecodeError::Version(version));
    }
    let delta = match r.read(2)? {
        0 => false,
        1 => true,
        _ => return Err(DecodeError::Malformed { what: "unknown packet kind", at_bit: r.position() }),
    };
    Ok(Header { delta, sequence: r.read(16)? as u16, timestamp_ms: r.read(32)? })
}

fn header(w: &mut BitWriter, delta: bool, seq: u16, ts: u32) {
    w.write(MAGIC as u32, 16);
    w.write(VERSION as u32, 8);
    w.write(u32::from(delta), 2);
    w.write(seq as u32, 16);
    w.write(ts, 32);
}

fn write_expressions(w: &mut BitWriter, e: &[(u8, u8)]) {
    let n = e.len().min(MAX_EXPRESSIONS);
    w.write(n as u32, 6);
    for &(k, v) in &e[..n] {
        w.write(k as u32, 8);
        w.write(v as u32, 8);
    }
}

/// Encodes a self-contained (full) packet.
pub fn encode_full(sequence: u16, timestamp_ms: u32, pose: &QuantPose) -> Vec<u8> {
    let mut w = BitWriter::new();
    header(&mut w, false, sequence, timestamp_ms);
    for v in pose.root {
        w.write((v as u32) & ((1 << POSITION_BITS) - 1), POSITION_BITS);
    }
    pose.root_rotation.write(&mut w);
    for j in &pose.joints {
        w.flag(j.is_some());
    }
    for q in pose.joints.iter().flatten() {
        q.write(&mut w);
    }
    write_expressions(&mut w, &pose.expressions);
    w.finish()
}

fn write_rot_delta(w: &mut BitWriter, base: Option<QuantQuat>, q: Option<QuantQuat>) {
    match (base, q) {
        (Some(b), Some(q)) if b.largest == q.largest => {
            w.flag(false); // difference follows
            for k in 0..3 {
                w.signed_golomb(q.c[k] as i32 - b.c[k] as i32, GOLOMB_ROT);
            }
        }
        (_, q) => {
            w.flag(true); // raw follows
            w.flag(q.is_some());
            if let Some(q) = q {
                q.write(w);
            }
        }
    }
}

/// Encodes `pose` as a delta against `base` (sent as sequence `baseline`).
pub fn encode_delta(sequence: u16, timestamp_ms: u32, baseline: u16, base: &QuantPose, pose: &QuantPose) -> Vec<u8> {
    let mut w = BitWriter::new();
    header(&mut w, true, sequence, timestamp_ms);
    w.write(baseline as u32, 16);
    for k in 0..3 {
        w.signed_golomb(pose.root[k] - base.root[k], GOLOMB_POS);
    }
    write_rot_delta(&mut w, Some(base.root_rotation), Some(pose.root_rotation));
    let changed: Vec<bool> = (0..BONE_COUNT).map(|i| pose.joints[i] != base.joints[i]).collect();
    for &c in &changed {
        w.flag(c);
    }
    for i in (0..BONE_COUNT).filter(|&i| changed[i]) {
        write_rot_delta(&mut w, base.joints[i], pose.joints[i]);
    }
    write_expressions(&mut w, &pose.expressions);
    w.finish()
}

fn read_rot_delta(r: &mut BitReader<'_>, base: Option<QuantQuat>) -> DecodeResult<Option<QuantQuat>> {
    if r.flag()? {
        return if r.flag()? { Ok(Some(QuantQuat::read(r)?)) } else { Ok(None) };
    }
    let Some(b) = base else {
        return Err(DecodeError::Malformed { what: "difference against an identity joint", at_bit: r.position() });
    };
    let mut c = [0i16; 3];
    for (slot, base) in c.iter_mut().zip(b.c) {
        let v = base as i32 + r.signed_golomb(GOLOMB_ROT)?;
        if v.abs() > HALF {
            return Err(DecodeError::Malformed { what: "quaternion difference out of range", at_bit: r.position() });
        }
        *slot = v as i16;
    }
    let q = QuantQuat { largest: b.largest, c };
    q.check(r.position())?;
    Ok(Some(q))
}

/// Decodes a packet; a delta needs the receiver's baseline `(sequence, pose)`.
pub fn decode(bytes: &[u8], baseline: Option<(u16, &QuantPose)>) -> DecodeResult<PosePacket> {
    let mut r = BitReader::new(bytes);
    let Header { delta, sequence, timestamp_ms } = read_header(&mut r, bytes.len())?;
    // The pose's parts are read into place and put together once at the end (a pose is
    // about 600 bytes and every client decodes thousands a second).
    let (root, root_rotation, joints, base_seq) = match delta {
        false => {
            let mut root = [0i32; 3];
            for v in &mut root {
                let raw = r.read(POSITION_BITS)?;
                // Sign-extend.
                *v = ((raw << (32 - POSITION_BITS)) as i32) >> (32 - POSITION_BITS);
            }
            let root_rotation = QuantQuat::read(&mut r)?;
            let mut present = [false; BONE_COUNT];
            for p in &mut present {
                *p = r.flag()?;
            }
            let mut joints = [None; BONE_COUNT];
            for i in (0..BONE_COUNT).filter(|&i| present[i]) {
                joints[i] = Some(QuantQuat::read(&mut r)?);
            }
            (root, root_rotation, joints, None)
        }
        true => {
            let wanted = r.read(16)? as u16;
            let base = match baseline {
                Some((s, b)) if s == wanted => b,
                other => return Err(DecodeError::MissingBaseline { wanted, held: other.map(|(s, _)| s) }),
            };
            let mut root = [0i32; 3];
            let lim = (1 << (POSITION_BITS - 1)) - 1;
            for (k, v) in root.iter_mut().enumerate() {
                let d = r.signed_golomb(GOLOMB_POS)?;
                *v = base.root[k]
                    .checked_add(d)
                    .filter(|x| x.abs() <= lim)
                    .ok_or(DecodeError::Malformed { what: "root position out of range", at_bit: r.position() })?;
            }
            let root_rotation = read_rot_delta(&mut r, Some(base.root_rotation))?
                .ok_or(DecodeError::Malformed { what: "root rotation cannot be absent", at_bit: r.position() })?;
            let mut changed = [false; BONE_COUNT];
            for c in &mut changed {
                *c = r.flag()?;
            }
            let mut joints = base.joints;
            for i in (0..BONE_COUNT).filter(|&i| changed[i]) {
                joints[i] = read_rot_delta(&mut r, base.joints[i])?;
            }
            (root, root_rotation, joints, Some(wanted))
        }
    };
    let n = r.read(6)? as usize;
    let mut expressions = Vec::with_capacity(n);
    for _ in 0..n {
        expressions.push((r.read(8)? as u8, r.read(8)? as u8));
    }
    let used = r.position().div_ceil(8);
    if used < bytes.len() {
        return Err(DecodeError::Trailing(bytes.len() - used));
    }
    Ok(PosePacket {
        sequence,
        timestamp_ms,
        baseline: base_seq,
        pose: QuantPose { root, root_rotation, joints, expressions },
    })
}
