//! glTF animation clips (CesiumMan's walk) played on an imported body: node transforms
//! sampled at a time, the skin's joints followed from their bind pose and turned into
//! canonical poses through the body's [`GltfRig`].

use crate::error::{AvatarError, Result};
use crate::gltf_skin::{globals, node_parents};
use crate::import::GltfRig;
use crate::skeleton::Pose;
use glam::{DMat3, DMat4, DQuat, DVec3, Quat, Vec3};
use vistel_humanoid::{ALL, BONE_COUNT};

/// What a channel animates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Property {
    Translation,
    Rotation,
    Scale,
}

/// One animation channel: keyframe times and values (xyz or xyzw).
#[derive(Debug, Clone)]
struct Channel {
    node: usize,
    property: Property,
    times: Vec<f32>,
    values: Vec<[f32; 4]>,
    step: bool,
}

/// A glTF animation, ready to pose the body it was imported with.
#[derive(Debug, Clone)]
pub struct GltfClip {
    /// Animation name (or `#index`).
    pub name: String,
    channels: Vec<Channel>,
    /// Default local TRS of every node.
    base: Vec<(DVec3, DQuat, DVec3)>,
    parents: Vec<Option<usize>>,
    rig: GltfRig,
    hips_offset: Vec3,
    duration: f32,
    keys: Vec<f32>,
}

fn err(source: &str, message: impl Into<String>) -> AvatarError {
    AvatarError::Import { source_name: source.to_string(), message: message.into() }
}

impl Channel {
    fn sample(&self, t: f32) -> [f32; 4] {
        let n = self.times.len();
        if n == 1 || t <= self.times[0] {
            return self.values[0];
        }
        if t >= self.times[n - 1] {
            return self.values[n - 1];
        }
        let k = self.times.partition_point(|&x| x <= t).clamp(1, n - 1);
        let (t0, t1) = (self.times[k - 1], self.times[k]);
        let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        let (a, b) = (self.values[k - 1], self.values[k]);
        if self.step {
            return a;
        }
        if self.property == Property::Rotation {
            let q = Quat::from_array(a).slerp(Quat::from_array(b), s);
            return q.to_array();
        }
        std::array::from_fn(|i| a[i] + (b[i] - a[i]) * s)
    }
}

impl GltfClip {
    /// Animation `index` of an imported document whose figure gave `rig`, for a body whose
    /// hips joint sits `hips_offset` above its origin.
    pub(crate) fn from_document(
        source: &str,
        doc: &gltf::Document,
        buffers: &[gltf::buffer::Data],
        rig: &GltfRig,
        hips_offset: Vec3,
        index: usize,
    ) -> Result<GltfClip> {
        let source = source.to_string();
        let parents = node_parents(&source, doc)?;
        let anim = doc
            .animations()
            .nth(index)
            .ok_or_else(|| err(&source, format!("no animation {index} (the file has {})", doc.animations().len())))?;
        let get = |b: gltf::Buffer| buffers.get(b.index()).map(|d| &d.0[..]);
        let mut channels = Vec::new();
        for ch in anim.channels() {
            use gltf::animation::util::ReadOutputs;
            let reader = ch.reader(get);
            let times: Vec<f32> = reader.read_inputs().ok_or_else(|| err(&source, "a channel has no times"))?.collect();
            let cubic = ch.sampler().interpolation() == gltf::animation::Interpolation::CubicSpline;
            let (property, values): (Property, Vec<[f32; 4]>) = match reader
                .read_outputs()
                .ok_or_else(|| err(&source, "a channel has no values"))?
            {
                ReadOutputs::Translations(v) => (Property::Translation, v.map(|x| [x[0], x[1], x[2], 0.0]).collect()),
                ReadOutputs::Scales(v) => (Property::Scale, v.map(|x| [x[0], x[1], x[2], 0.0]).collect()),
                ReadOutputs::Rotations(v) => (Property::Rotation, v.into_f32().collect()),
                ReadOutputs::MorphTargetWeights(_) => continue,
            };
            // Cubic splines store (in-tangent, value, out-tangent) per key: keep the values.
            let values: Vec<[f32; 4]> = if cubic { values.chunks_exact(3).map(|c| c[1]).collect() } else { values };
            if times.is_empty() || times.len() != values.len() {
                return Err(err(&source, format!("a channel has {} times for {} values", times.len(), values.len())));
            }
            if times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] < w[0]) {
                return Err(err(&source, "a channel's times are not finite and increasing"));
            }
            if values.iter().flatten().any(|v| !v.is_finite()) {
                return Err(err(&source, "a channel has a non-finite value"));
            }
            let step = ch.sampler().interpolation() == gltf::animation::Interpolation::Step;
            channels.push(Channel { node: ch.target().node().index(), property, times, values, step });
        }
        if channels.is_empty() {
            return Err(err(&source, "the animation moves no node"));
        }
        let base = doc
            .nodes()
            .map(|n| {
                let (t, r, s) = n.transform().decomposed();
                (
                    DVec3::from_array(t.map(f64::from)),
                    DQuat::from_array(r.map(f64::from)).normalize(),
                    DVec3::from_array(s.map(f64::from)),
                )
            })
            .collect();
        let mut keys: Vec<f32> = channels.iter().flat_map(|c| c.times.iter().copied()).collect();
        keys.sort_by(f32::total_cmp);
        keys.dedup();
        let duration = *keys.last().expect("channels have times");
        Ok(GltfClip {
            name: anim.name().map_or_else(|| format!("#{index}"), str::to_string),
            channels,
            base,
            parents,
            rig: rig.clone(),
            hips_offset,
            duration,
            keys,
        })
    }

    /// The same clip for a body whose hips joint sits `offset` above its origin (a canonical
    /// pose fits any body; only the root placement depends on it).
    pub fn with_hips_offset(mut self, offset: Vec3) -> GltfClip {
        self.hips_offset = offset;
        self
    }

    /// Length in seconds.
    pub fn duration(&self) -> f32 {
        self.duration
    }

    /// Keyframe count (the clip's frames: every distinct key time).
    pub fn frame_count(&self) -> usize {
        self.keys.len()
    }

    /// The pose at keyframe `frame`.
    pub fn pose(&self, frame: usize) -> Result<Pose> {
        let t = *self.keys.get(frame).ok_or(AvatarError::FrameOutOfRange { frame, count: self.keys.len() })?;
        Ok(self.pose_at_time(t))
    }

    /// The canonical pose at `t` seconds (looping).
    pub fn pose_at_time(&self, t: f32) -> Pose {
        let t = if self.duration > 0.0 && t.is_finite() { t.rem_euclid(self.duration) } else { 0.0 };
        let mut trs = self.base.clone();
        for c in &self.channels {
            let v = c.sample(t);
            let Some(slot) = trs.get_mut(c.node) else { continue };
            match c.property {
                Property::Translation => slot.0 = DVec3::new(v[0].into(), v[1].into(), v[2].into()),
                Property::Scale => slot.2 = DVec3::new(v[0].into(), v[1].into(), v[2].into()),
                Property::Rotation => slot.1 = Quat::from_array(v).as_dquat().normalize(),
            }
        }
        let local: Vec<DMat4> = trs.iter().map(|&(t, r, s)| DMat4::from_scale_rotation_translation(s, r, t)).collect();
        let g = globals(&self.parents, &local);
        let frame = self.rig.frame;
        let frame_rot = DQuat::from_mat4(&frame).normalize();
        // World rotation of each mapped bone: its node's motion from the bind pose, seen in
        // the figure's frame, after undoing the T-pose straightening.
        let mut world = [DQuat::IDENTITY; BONE_COUNT];
        let mut mapped = [false; BONE_COUNT];
        let mut pose = Pose::default();
        for b in ALL {
            let Some(n) = self.rig.nodes[b.index()] else { continue };
            let Some(gn) = g.get(n) else { continue };
            let motion = *gn * self.rig.bind[b.index()].inverse();
            let m3 = DMat3::from_mat4(motion);
            let rot = DQuat::from_mat3(&orthonormal(m3)).normalize();
            world[b.index()] =
                (frame_rot * rot * frame_rot.inverse() * self.rig.straighten[b.index()].inverse()).normalize();
            mapped[b.index()] = true;
            if b == vistel_humanoid::Bone::Hips {
                let at = frame.transform_point3(gn.w_axis.truncate());
                pose.root_position = at.as_vec3() - self.hips_offset;
            }
        }
        for b in ALL {
            if !mapped[b.index()] {
                continue;
            }
            let mut parent = b.parent();
            while let Some(p) = parent {
                if mapped[p.index()] {
                    break;
                }
                parent = p.parent();
            }
            let above = parent.map_or(DQuat::IDENTITY, |p| world[p.index()]);
            pose.rotations[b.index()] = (above.inverse() * world[b.index()]).normalize().as_quat();
        }
        pose.sanitize();
        pose
    }
}

/// The rotation nearest to `m` (columns normalised and made orthogonal; a scale in the file
/// is ignored).
fn orthonormal(m: DMat3) -> DMat3 {
    let x = m.x_axis.normalize_or(DVec3::X);
    let y = (m.y_axis - x * x.dot(m.y_axis)).normalize_or(DVec3::Y);
    let z = x.cross(y);
    DMat3::from_cols(x, y, z)
}
