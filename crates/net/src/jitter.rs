//! The receiving side of pose streaming: clock offset estimation and a jitter buffer with
//! snapshot interpolation (slerp for rotations, cubic Hermite for positions), an adaptive
//! delay near three send intervals, and bounded extrapolation.

use glam::{Quat, Vec3};
use std::collections::VecDeque;
use vistel_humanoid::BONE_COUNT;

/// A pose as the receiver uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    /// Root position.
    pub root_position: Vec3,
    /// Root orientation.
    pub root_rotation: Quat,
    /// Local rotations per canonical bone.
    pub rotations: [Quat; BONE_COUNT],
}

/// How a sample was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleKind {
    /// Between two received snapshots.
    Interpolated,
    /// Beyond the newest snapshot, within the extrapolation limit.
    Extrapolated,
    /// Beyond the extrapolation limit: the last extrapolated pose is held (a freeze).
    Held,
}

/// Tuning of a [`JitterBuffer`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JitterConfig {
    /// Delay as a multiple of the measured send interval.
    pub interval_factor: f64,
    /// Extra delay per second of measured arrival jitter (its 95th percentile).
    pub jitter_factor: f64,
    /// Longest extrapolation, seconds.
    pub max_extrapolation: f64,
    /// Snapshots kept.
    pub capacity: usize,
}

impl Default for JitterConfig {
    fn default() -> Self {
        JitterConfig { interval_factor: 3.0, jitter_factor: 1.0, max_extrapolation: 0.1, capacity: 64 }
    }
}

/// Estimates the receiver-minus-sender clock offset as the smallest recent
/// `arrival − sent` (the packets that were delayed least), and the arrival jitter above it.
#[derive(Debug, Clone, Default)]
pub struct ClockOffset {
    recent: VecDeque<f64>,
}

impl ClockOffset {
    const WINDOW: usize = 128;

    /// Records one packet's `arrival − sent`.
    pub fn observe(&mut self, arrival_minus_sent: f64) {
        if !arrival_minus_sent.is_finite() {
            return;
        }
        if self.recent.len() == Self::WINDOW {
            self.recent.pop_front();
        }
        self.recent.push_back(arrival_minus_sent);
    }

    /// The offset (receiver time = sender time + offset + network delay ≥ 0).
    pub fn offset(&self) -> Option<f64> {
        self.recent.iter().copied().reduce(f64::min)
    }

    /// 95th percentile of the extra delay above the fastest packets, seconds.
    pub fn jitter_p95(&self) -> f64 {
        let Some(min) = self.offset() else { return 0.0 };
        let mut d: Vec<f64> = self.recent.iter().map(|v| v - min).collect();
        d.sort_by(f64::total_cmp);
        d.get((d.len().saturating_sub(1)) * 95 / 100).copied().unwrap_or(0.0)
    }
}

#[derive(Debug, Clone)]
struct Snapshot {
    sent: f64,
    pose: PoseSample,
}

/// Buffers snapshots and plays them back a little behind, smoothly.
#[derive(Debug, Clone)]
pub struct JitterBuffer {
    config: JitterConfig,
    snapshots: VecDeque<Snapshot>,
    clock: ClockOffset,
    interval: Option<f64>,
    /// Packets refused as duplicates or as too old to matter.
    pub dropped: u64,
}

fn hermite(p0: Vec3, m0: Vec3, p1: Vec3, m1: Vec3, t: f32) -> Vec3 {
    let (t2, t3) = (t * t, t * t * t);
    p0 * (2.0 * t3 - 3.0 * t2 + 1.0) + m0 * (t3 - 2.0 * t2 + t) + p1 * (-2.0 * t3 + 3.0 * t2) + m1 * (t3 - t2)
}

impl JitterBuffer {
    /// An empty buffer.
    pub fn new(config: JitterConfig) -> Self {
        JitterBuffer { config, snapshots: VecDeque::new(), clock: ClockOffset::default(), interval: None, dropped: 0 }
    }

    /// The current playback delay behind the sender's clock, seconds.
    pub fn delay(&self) -> f64 {
        let interval = self.interval.unwrap_or(1.0 / 30.0);
        self.config.interval_factor * interval + self.config.jitter_factor * self.clock.jitter_p95()
    }

    /// Adds a snapshot sent at `sent` (sender clock, s) that arrived at `arrival` (receiver
    /// clock, s). Duplicates and snapshots older than the playback window are dropped.
    pub fn push(&mut self, sent: f64, arrival: f64, pose: PoseSample) {
        if !sent.is_finite() || !arrival.is_finite() {
            self.dropped += 1;
            return;
        }
        self.clock.observe(arrival - sent);
        if self.snapshots.iter().any(|s| (s.sent - sent).abs() < 1e-9) {
            self.dropped += 1;
            return;
        }
        // Send interval: a slow average of gaps between consecutive sender times.
        if let Some(newest) = self.snapshots.back()
            && sent > newest.sent
        {
            let gap = sent - newest.sent;
            if gap < 1.0 {
                self.interval = Some(self.interval.map_or(gap, |i| 0.9 * i + 0.1 * gap.min(4.0 * i)));
            }
        }
        let at = self.snapshots.iter().position(|s| s.sent > sent).unwrap_or(self.snapshots.len());
        self.snapshots.insert(at, Snapshot { sent, pose });
        while self.snapshots.len() > self.config.capacity {
            self.snapshots.pop_front();
        }
    }

    /// Sender time being played back at receiver time `now`.
    pub fn playback_time(&self, now: f64) -> Option<f64> {
        Some(now - self.clock.offset()? - self.delay())
    }

    /// The pose to show at receiver time `now`.
    pub fn sample(&mut self, now: f64) -> Option<(PoseSample, SampleKind)> {
        let t = self.playback_time(now)?;
        let n = self.snapshots.len();
        if n == 0 {
            return None;
        }
        // Forget snapshots no longer needed (keep one before t).
        while self.snapshots.len() > 2 && self.snapshots[1].sent <= t {
            self.snapshots.pop_front();
        }
        let s = &self.snapshots;
        let out = if t <= s[0].sent || s.len() == 1 {
            (s[0].pose, if t <= s[0].sent { SampleKind::Interpolated } else { SampleKind::Held })
        } else if let Some(i) = (0..s.len() - 1).find(|&i| s[i].sent <= t && t <= s[i + 1].sent) {
            let (a, b) = (&s[i], &s[i + 1]);
            let u = ((t - a.sent) / (b.sent - a.sent)) as f32;
            let prev = if i > 0 { &s[i - 1] } else { a };
            let next = s.get(i + 2).unwrap_or(b);
            let span = (b.sent - a.sent) as f32;
            let tangent = |x: &Snapshot, y: &Snapshot| {
                let dt = (y.sent - x.sent) as f32;
                if dt > 0.0 { (y.pose.root_position - x.pose.root_position) / dt * span } else { Vec3::ZERO }
            };
            let mut p = a.pose;
            p.root_position =
                hermite(a.pose.root_position, tangent(prev, b), b.pose.root_position, tangent(a, next), u);
            p.root_rotation = a.pose.root_rotation.slerp(b.pose.root_rotation, u);
            for k in 0..BONE_COUNT {
                p.rotations[k] = a.pose.rotations[k].slerp(b.pose.rotations[k], u);
            }
            (p, SampleKind::Interpolated)
        } else {
            // Beyond the newest: extrapolate from the last two, for a bounded time.
            let (a, b) = (&s[s.len() - 2], &s[s.len() - 1]);
            let over = t - b.sent;
            let limited = over.min(self.config.max_extrapolation);
            let u = 1.0 + (limited / (b.sent - a.sent).max(1e-6)) as f32;
            let mut p = b.pose;
            p.root_position = a.pose.root_position.lerp(b.pose.root_position, u);
            p.root_rotation = a.pose.root_rotation.slerp(b.pose.root_rotation, u).normalize();
            for k in 0..BONE_COUNT {
                p.rotations[k] = a.pose.rotations[k].slerp(b.pose.rotations[k], u).normalize();
            }
            (p, if over <= self.config.max_extrapolation { SampleKind::Extrapolated } else { SampleKind::Held })
        };
        Some(out)
    }
}
