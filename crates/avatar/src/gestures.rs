//! Procedural meeting gestures so a seated participant looks alive: breathing, small head
//! turns and nods, talking hand gestures, and a wave on request. Deterministic for a seed;
//! every angle stays within the joints' ranges.

use crate::skeleton::Pose;
use glam::Quat;
use vistel_humanoid::{Bone, Motion};

/// Smooth pseudo-random signal in `[-1, 1]`: a sum of incommensurate sines.
fn wobble(t: f32, seed: f32) -> f32 {
    let a = (t * 0.31 + seed * 1.7).sin() * 0.5;
    let b = (t * 0.73 + seed * 2.9).sin() * 0.3;
    let c = (t * 1.37 + seed * 0.6).sin() * 0.2;
    a + b + c
}

/// Composes `deg` of an anatomical motion (clamped to the joint's range) onto `bone`.
fn add(p: &mut Pose, bone: Bone, motion: Motion, deg: f32) {
    if let Some((lo, hi)) = bone.range(motion)
        && let Some(q) = bone.anatomical_rotation(motion, deg.clamp(lo, hi))
    {
        // The abduction zero of the upper arm is the hanging arm: measure from the rest (90°).
        let rest = if matches!((bone, motion), (Bone::LeftUpperArm | Bone::RightUpperArm, Motion::Abduction)) {
            bone.anatomical_rotation(motion, 90.0).unwrap_or(Quat::IDENTITY).inverse()
        } else {
            Quat::IDENTITY
        };
        p.rotations[bone.index()] = (q * rest * p.rotations[bone.index()]).normalize();
    }
}

/// A gesture generator for one participant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gestures {
    seed: f32,
    /// When a wave started (seconds), if one is playing.
    wave_start: Option<f32>,
    /// When a requested nod (yes) started.
    nod_start: Option<f32>,
    /// When a requested head shake (no) started.
    shake_start: Option<f32>,
    /// Whether the participant is talking (more hand and head motion).
    pub talking: bool,
}

/// How long a wave lasts, seconds.
pub const WAVE_SECONDS: f32 = 2.5;

/// How long a requested nod or head shake lasts, seconds (three swings).
pub const NOD_SECONDS: f32 = 1.5;

impl Gestures {
    /// A generator; `seed` varies the motion between participants.
    pub fn new(seed: u32) -> Self {
        Gestures {
            seed: (seed % 1000) as f32 * 0.618,
            wave_start: None,
            nod_start: None,
            shake_start: None,
            talking: true,
        }
    }

    /// Starts a wave at time `t`.
    pub fn wave(&mut self, t: f32) {
        self.wave_start = Some(t);
    }

    /// Starts a nod ("yes": the head dips three times) at time `t`.
    pub fn nod(&mut self, t: f32) {
        self.nod_start = Some(t);
    }

    /// Starts a head shake ("no": the head turns left and right three times) at time `t`.
    pub fn shake(&mut self, t: f32) {
        self.shake_start = Some(t);
    }

    /// Whether a wave is playing at `t`.
    pub fn waving(&self, t: f32) -> bool {
        self.wave_start.is_some_and(|s| t >= s && t < s + WAVE_SECONDS)
    }

    /// `base` with the gestures at time `t` (seconds) composed on top.
    pub fn apply(&self, base: &Pose, t: f32) -> Pose {
        let t = if t.is_finite() { t } else { 0.0 };
        let s = self.seed;
        let mut p = *base;
        // Breathing: 0.25 Hz, a degree and a half of chest flexion.
        let breath = (t * std::f32::consts::TAU * 0.25 + s).sin();
        add(&mut p, Bone::Chest, Motion::Flexion, 1.5 * breath);
        add(&mut p, Bone::UpperChest, Motion::Flexion, -0.8 * breath);
        // Head: slow turns and small nods, livelier when talking.
        let liveliness = if self.talking { 1.0 } else { 0.5 };
        add(&mut p, Bone::Head, Motion::Twist, 14.0 * liveliness * wobble(t * 0.5, s));
        let nod = (t * 2.1 + s).sin().max(0.0).powi(4);
        add(&mut p, Bone::Neck, Motion::Flexion, 6.0 * liveliness * nod + 2.0 * wobble(t, s + 3.0));
        // Requested nods and shakes: three swings under a sine envelope.
        for (start, bone, motion, amplitude) in
            [(self.nod_start, Bone::Neck, Motion::Flexion, 14.0), (self.shake_start, Bone::Head, Motion::Twist, 28.0)]
        {
            if let Some(start) = start {
                let u = (t - start) / NOD_SECONDS;
                if (0.0..1.0).contains(&u) {
                    let env = (u * std::f32::consts::PI).sin();
                    let swing = (u * 3.0 * std::f32::consts::TAU).sin();
                    let swing = if motion == Motion::Flexion { swing.abs() } else { swing };
                    add(&mut p, bone, motion, amplitude * env * swing);
                }
            }
        }
        // Talking hands: the forearms lift and fall a little, the wrists turn.
        if self.talking {
            for (bone, phase) in [(Bone::LeftLowerArm, 0.0), (Bone::RightLowerArm, 1.9)] {
                add(&mut p, bone, Motion::Flexion, 12.0 * wobble(t * 1.8, s + phase).max(-0.3));
            }
            add(&mut p, Bone::LeftHand, Motion::Flexion, 10.0 * wobble(t * 2.3, s + 5.0));
            add(&mut p, Bone::RightHand, Motion::Flexion, 10.0 * wobble(t * 2.3, s + 7.0));
        }
        // Wave: the right arm rises from wherever it is, the elbow bends, the forearm swings;
        // the whole gesture fades in and out so it starts and ends on the base pose.
        if let Some(start) = self.wave_start {
            let u = (t - start) / WAVE_SECONDS;
            if (0.0..1.0).contains(&u) {
                let env = (u * std::f32::consts::PI).sin().clamp(0.0, 1.0);
                let swing = (t * std::f32::consts::TAU * 1.8).sin();
                let mut up = Pose::default();
                add(&mut up, Bone::RightUpperArm, Motion::Abduction, 150.0);
                add(&mut up, Bone::RightLowerArm, Motion::Flexion, 100.0);
                add(&mut up, Bone::RightLowerArm, Motion::Twist, 35.0 * swing);
                add(&mut up, Bone::RightHand, Motion::Abduction, 20.0 * swing);
                for b in [Bone::RightUpperArm, Bone::RightLowerArm, Bone::RightHand] {
                    let k = b.index();
                    p.rotations[k] = p.rotations[k].slerp(up.rotations[k], env).normalize();
                }
            }
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::proportions::BodyParams;
    use glam::Vec3;

    #[test]
    fn a_nod_dips_the_head_and_a_shake_turns_it_then_both_end() {
        let base = Pose::rest(Vec3::ZERO);
        let quiet = Gestures::new(5);
        let (mut nod, mut shake) = (quiet, quiet);
        nod.nod(1.0);
        shake.shake(1.0);
        let neck = Bone::Neck.index();
        let head = Bone::Head.index();
        // At a swing's peak near the middle: the nod has bent the neck, the shake turned the head.
        let t = 1.0 + NOD_SECONDS * 5.0 / 12.0;
        let angle = |a: Quat, b: Quat| a.angle_between(b).to_degrees();
        let q = quiet.apply(&base, t);
        assert!(angle(nod.apply(&base, t).rotations[neck], q.rotations[neck]) > 4.0);
        assert!(angle(shake.apply(&base, t).rotations[head], q.rotations[head]) > 8.0);
        // Before and after, exactly the quiet motion.
        for t in [0.5, 1.0 + NOD_SECONDS + 0.01] {
            assert_eq!(nod.apply(&base, t), quiet.apply(&base, t));
            assert_eq!(shake.apply(&base, t), quiet.apply(&base, t));
        }
    }

    #[test]
    fn gestures_are_smooth_deterministic_and_the_wave_lifts_the_hand() {
        let base = Pose::rest(Vec3::ZERO);
        let g = Gestures::new(3);
        assert_eq!(g.apply(&base, 1.3), Gestures::new(3).apply(&base, 1.3));
        assert_ne!(g.apply(&base, 1.3), Gestures::new(4).apply(&base, 1.3));
        // Continuity: 1/60 s apart, no joint moves more than a few degrees.
        for k in 0..600 {
            let t = k as f32 / 60.0;
            let (a, b) = (g.apply(&base, t), g.apply(&base, t + 1.0 / 60.0));
            assert!(a.max_angle_to(&b) < 3.0, "jump of {}° at {t}", a.max_angle_to(&b));
        }
        let skel = BodyParams::default().skeleton().expect("skeleton");
        let mut w = g;
        w.wave(10.0);
        let hand_y = |p: &Pose| {
            skel.forward_kinematics(p.root_position, p.root_rotation, &p.rotations)[Bone::RightHand.index()]
                .translation
                .y
        };
        let head_y = skel.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &[])[Bone::Head.index()].translation.y;
        let mid = w.apply(&base, 10.0 + WAVE_SECONDS / 2.0);
        assert!(w.waving(11.0) && !w.waving(14.0));
        for k in 0..200 {
            let t = 9.9 + k as f32 / 60.0;
            let step = w.apply(&base, t).max_angle_to(&w.apply(&base, t + 1.0 / 60.0));
            assert!(step < 8.0, "the wave jumps {step}° at {t}");
        }
        assert!(hand_y(&mid) > head_y, "the waving hand is above the head: {} vs {head_y}", hand_y(&mid));
        assert!(w.apply(&base, f32::NAN).rotations.iter().all(|q| q.is_finite()));
    }
}
