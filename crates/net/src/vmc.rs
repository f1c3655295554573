//! VMC protocol input (OSC over UDP, default port 39539), as sent by VSeeFace and other
//! trackers: bone and root transforms and blend-shape values, mapped from Unity
//! `HumanBodyBones` (left-handed) onto the canonical skeleton (right-handed: Z flipped).

use crate::osc::{OscArg, OscMessage, decode_packet};
use glam::{Quat, Vec3};
use std::collections::BTreeMap;
use std::net::UdpSocket;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use vistel_humanoid::{BONE_COUNT, Bone};

/// The VMC default port.
pub const DEFAULT_PORT: u16 = 39539;

/// Unity (left-handed, Z forward) to ours (right-handed): mirror Z.
pub fn position_from_unity(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(x, y, -z)
}

/// Unity quaternion to ours under the Z mirror.
pub fn rotation_from_unity(x: f32, y: f32, z: f32, w: f32) -> Quat {
    let q = Quat::from_xyzw(-x, -y, z, w);
    if q.is_finite() && q.length_squared() > 1e-12 { q.normalize() } else { Quat::IDENTITY }
}

/// What the VMC sender has said so far.
#[derive(Debug, Clone, PartialEq)]
pub struct VmcState {
    /// Root position (ours).
    pub root_position: Vec3,
    /// Root orientation (ours).
    pub root_rotation: Quat,
    /// Local rotations per canonical bone.
    pub rotations: [Quat; BONE_COUNT],
    /// Which bones the sender has sent (the others keep their rest rotation).
    pub sent: [bool; BONE_COUNT],
    /// Blend-shape values applied by the last `/VMC/Ext/Blend/Apply`.
    pub blend: BTreeMap<String, f32>,
    /// Values received since the last apply.
    pending_blend: BTreeMap<String, f32>,
    /// `/VMC/Ext/OK` status (1 = model loaded and tracking), if sent.
    pub ok: Option<i32>,
    /// Sender time from `/VMC/Ext/T`.
    pub time: Option<f32>,
    /// Messages applied.
    pub applied: u64,
    /// Messages with an address this receiver does not use.
    pub ignored: u64,
    /// Messages refused: wrong argument types or counts, unknown bone names, bad packets.
    pub dropped: u64,
}

impl Default for VmcState {
    fn default() -> Self {
        VmcState {
            root_position: Vec3::ZERO,
            root_rotation: Quat::IDENTITY,
            rotations: [Quat::IDENTITY; BONE_COUNT],
            sent: [false; BONE_COUNT],
            blend: BTreeMap::new(),
            pending_blend: BTreeMap::new(),
            ok: None,
            time: None,
            applied: 0,
            ignored: 0,
            dropped: 0,
        }
    }
}

fn floats(args: &[OscArg], from: usize, n: usize) -> Option<Vec<f32>> {
    let v: Vec<f32> = args
        .get(from..from + n)?
        .iter()
        .filter_map(|a| if let OscArg::Float(f) = a { Some(*f) } else { None })
        .collect();
    (v.len() == n && v.iter().all(|f| f.is_finite())).then_some(v)
}

impl VmcState {
    /// Applies one UDP packet (a message or a bundle).
    pub fn apply_packet(&mut self, bytes: &[u8]) {
        match decode_packet(bytes) {
            Ok(msgs) => msgs.iter().for_each(|m| self.apply(m)),
            Err(_) => self.dropped += 1,
        }
    }

    /// Applies one message.
    pub fn apply(&mut self, m: &OscMessage) {
        let ok = match m.address.as_str() {
            "/VMC/Ext/Bone/Pos" => match (m.args.first(), floats(&m.args, 1, 7)) {
                (Some(OscArg::Str(name)), Some(f)) => match Bone::from_unity_name(name) {
                    Some(b) => {
                        self.rotations[b.index()] = rotation_from_unity(f[3], f[4], f[5], f[6]);
                        self.sent[b.index()] = true;
                        true
                    }
                    None => false,
                },
                _ => false,
            },
            "/VMC/Ext/Root/Pos" => match (m.args.first(), floats(&m.args, 1, 7)) {
                (Some(OscArg::Str(_)), Some(f)) => {
                    self.root_position = position_from_unity(f[0], f[1], f[2]);
                    self.root_rotation = rotation_from_unity(f[3], f[4], f[5], f[6]);
                    true
                }
                _ => false,
            },
            "/VMC/Ext/Blend/Val" => match (m.args.first(), floats(&m.args, 1, 1)) {
                (Some(OscArg::Str(name)), Some(f)) if name.len() <= 64 && self.pending_blend.len() < 256 => {
                    self.pending_blend.insert(name.clone(), f[0].clamp(0.0, 1.0));
                    true
                }
                _ => false,
            },
            "/VMC/Ext/Blend/Apply" => {
                let p = std::mem::take(&mut self.pending_blend);
                self.blend.extend(p);
                true
            }
            "/VMC/Ext/OK" => match m.args.first() {
                Some(OscArg::Int(v)) => {
                    self.ok = Some(*v);
                    true
                }
                _ => false,
            },
            "/VMC/Ext/T" => match floats(&m.args, 0, 1) {
                Some(f) => {
                    self.time = Some(f[0]);
                    true
                }
                None => false,
            },
            _ => {
                self.ignored += 1;
                return;
            }
        };
        if ok { self.applied += 1 } else { self.dropped += 1 }
    }
}

/// A VMC receiver listening on a UDP port in a background thread.
#[derive(Debug)]
pub struct VmcReceiver {
    state: Arc<Mutex<VmcState>>,
    port: u16,
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl VmcReceiver {
    /// Binds `addr` (e.g. `0.0.0.0:39539`, or port 0 for any free port) and starts listening.
    pub fn bind(addr: &str) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_read_timeout(Some(Duration::from_millis(50)))?;
        let port = socket.local_addr()?.port();
        let state = Arc::new(Mutex::new(VmcState::default()));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (s, st) = (state.clone(), stop.clone());
        let thread = std::thread::Builder::new().name("vmc-receiver".into()).spawn(move || {
            let mut buf = vec![0u8; 65536];
            while !st.load(std::sync::atomic::Ordering::Relaxed) {
                if let Ok((n, _)) = socket.recv_from(&mut buf)
                    && let Ok(mut g) = s.lock()
                {
                    g.apply_packet(&buf[..n]);
                }
            }
        })?;
        Ok(VmcReceiver { state, port, stop, thread: Some(thread) })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// A copy of the current state.
    pub fn state(&self) -> VmcState {
        self.state.lock().map(|g| g.clone()).unwrap_or_default()
    }
}

impl Drop for VmcReceiver {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
