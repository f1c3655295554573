//! BVH motion capture: a parser, a player and retargeting onto the canonical skeleton
//! (the CMU clips of Debian's `assimp-testmodels`, `/usr/share/assimp/models/BVH/`).

use crate::error::{AvatarError, Result};
use crate::skeleton::{Joint, Pose, Skeleton};
use glam::{Quat, Vec3};
use vistel_humanoid::{ALL, BONE_COUNT, Bone};

/// Most joints a BVH file may declare.
const MAX_JOINTS: usize = 1024;
/// Most frames a BVH file may hold.
const MAX_FRAMES: usize = 2_000_000;

/// One animated channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Translation along X.
    XPosition,
    /// Translation along Y.
    YPosition,
    /// Translation along Z.
    ZPosition,
    /// Rotation about X (degrees).
    XRotation,
    /// Rotation about Y.
    YRotation,
    /// Rotation about Z.
    ZRotation,
}

/// A parsed BVH clip.
#[derive(Debug, Clone)]
pub struct BvhClip {
    name: String,
    skeleton: Skeleton,
    /// Channels of each joint, in file order.
    channels: Vec<Vec<Channel>>,
    /// Offset of each joint's first child or end site (its bone direction at rest).
    tips: Vec<Vec3>,
    /// Frame values, `frames × channel_count`.
    values: Vec<f32>,
    channel_count: usize,
    frame_time: f32,
}

struct Parser<'a> {
    name: &'a str,
    tokens: Vec<(usize, &'a str)>,
    pos: usize,
}

impl<'a> Parser<'a> {
    fn err<T>(&self, message: impl Into<String>) -> Result<T> {
        // The line of the token just read (the one that was wrong).
        let line = self.tokens.get(self.pos.saturating_sub(1)).map_or(0, |t| t.0);
        Err(AvatarError::Bvh { source_name: self.name.into(), line, message: message.into() })
    }
    fn next(&mut self) -> Result<&'a str> {
        match self.tokens.get(self.pos) {
            Some(&(_, t)) => {
                self.pos += 1;
                Ok(t)
            }
            None => self.err("unexpected end of file"),
        }
    }
    fn expect(&mut self, want: &str) -> Result<()> {
        let got = self.next()?;
        if got.eq_ignore_ascii_case(want) { Ok(()) } else { self.err(format!("expected `{want}`, found `{got}`")) }
    }
    fn number(&mut self) -> Result<f32> {
        let t = self.next()?;
        match t.parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => self.err(format!("expected a finite number, found `{t}`")),
        }
    }
}

impl BvhClip {
    /// Parses BVH text; `name` appears in error messages.
    pub fn parse(name: &str, text: &str) -> Result<Self> {
        let tokens: Vec<(usize, &str)> =
            text.lines().enumerate().flat_map(|(i, l)| l.split_whitespace().map(move |t| (i + 1, t))).collect();
        let mut p = Parser { name, tokens, pos: 0 };
        p.expect("HIERARCHY")?;
        let mut joints: Vec<Joint> = Vec::new();
        let mut channels: Vec<Vec<Channel>> = Vec::new();
        let mut tips: Vec<Option<Vec3>> = Vec::new();
        let kw = p.next()?;
        if !kw.eq_ignore_ascii_case("ROOT") {
            return p.err(format!("expected ROOT, found `{kw}`"));
        }
        // Iterative descent with an explicit stack of open joints.
        let mut stack: Vec<Option<usize>> = Vec::new();
        let mut pending_name = Some(p.next()?.to_string());
        loop {
            if let Some(jname) = pending_name.take() {
                if joints.len() >= MAX_JOINTS {
                    return p.err(format!("more than {MAX_JOINTS} joints"));
                }
                p.expect("{")?;
                p.expect("OFFSET")?;
                let offset = Vec3::new(p.number()?, p.number()?, p.number()?);
                p.expect("CHANNELS")?;
                let n = p.number()?;
                if !(0.0..=6.0).contains(&n) || n.fract() != 0.0 {
                    return p.err(format!("joint `{jname}` declares {n} channels (0 to 6 allowed)"));
                }
                let mut ch = Vec::new();
                for _ in 0..n as usize {
                    let t = p.next()?;
                    ch.push(match t.to_ascii_lowercase().as_str() {
                        "xposition" => Channel::XPosition,
                        "yposition" => Channel::YPosition,
                        "zposition" => Channel::ZPosition,
                        "xrotation" => Channel::XRotation,
                        "yrotation" => Channel::YRotation,
                        "zrotation" => Channel::ZRotation,
                        _ => return p.err(format!("unknown channel `{t}`")),
                    });
                }
                let parent = stack.last().copied().flatten();
                if let Some(par) = parent {
                    tips[par].get_or_insert(offset);
                }
                joints.push(Joint { name: jname, parent, offset });
                channels.push(ch);
                tips.push(None);
                stack.push(Some(joints.len() - 1));
            }
            let t = p.next()?;
            match t.to_ascii_uppercase().as_str() {
                "JOINT" => pending_name = Some(p.next()?.to_string()),
                "END" => {
                    p.expect("Site")?;
                    p.expect("{")?;
                    p.expect("OFFSET")?;
                    let o = Vec3::new(p.number()?, p.number()?, p.number()?);
                    p.expect("}")?;
                    if let Some(Some(j)) = stack.last() {
                        tips[*j].get_or_insert(o);
                    }
                }
                "}" => {
                    stack.pop();
                    if stack.is_empty() {
                        break;
                    }
                }
                _ => return p.err(format!("unexpected `{t}` in the hierarchy")),
            }
        }
        p.expect("MOTION")?;
        p.expect("Frames:")?;
        let frames = p.number()?;
        if !(0.0..=MAX_FRAMES as f32).contains(&frames) || frames.fract() != 0.0 {
            return p.err(format!("frame count {frames} is not a whole number up to {MAX_FRAMES}"));
        }
        p.expect("Frame")?;
        p.expect("Time:")?;
        let frame_time = p.number()?;
        if frame_time <= 0.0 {
            return p.err(format!("frame time {frame_time} must be positive"));
        }
        let channel_count: usize = channels.iter().map(Vec::len).sum();
        let total = frames as usize * channel_count;
        let mut values = Vec::with_capacity(total.min(64 << 20));
        for _ in 0..total {
            values.push(p.number()?);
        }
        if p.pos != p.tokens.len() {
            return p.err(format!("{} values after the last frame", p.tokens.len() - p.pos));
        }
        let skeleton = Skeleton::new(joints)?;
        let tips = tips.into_iter().map(|t| t.unwrap_or(Vec3::ZERO)).collect();
        Ok(BvhClip { name: name.into(), skeleton, channels, tips, values, channel_count, frame_time })
    }

    /// Reads and parses a file.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| AvatarError::Bvh {
            source_name: path.display().to_string(),
            line: 0,
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(&path.display().to_string(), &text)
    }

    /// The clip's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The file's skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.values.len().checked_div(self.channel_count).unwrap_or(0)
    }

    /// Seconds per frame.
    pub fn frame_time(&self) -> f32 {
        self.frame_time
    }

    /// Duration in seconds.
    pub fn duration(&self) -> f32 {
        self.frame_count() as f32 * self.frame_time
    }

    /// Root translation and per-joint local rotations of a frame, in the file's units.
    pub fn frame(&self, frame: usize) -> Result<(Vec3, Vec<Quat>)> {
        if frame >= self.frame_count() {
            return Err(AvatarError::FrameOutOfRange { frame, count: self.frame_count() });
        }
        let row = &self.values[frame * self.channel_count..(frame + 1) * self.channel_count];
        let mut k = 0;
        let mut root = Vec3::ZERO;
        let mut rots = Vec::with_capacity(self.channels.len());
        for (j, ch) in self.channels.iter().enumerate() {
            let mut q = Quat::IDENTITY;
            for c in ch {
                let v = row[k];
                k += 1;
                match c {
                    Channel::XPosition if j == 0 => root.x = v,
                    Channel::YPosition if j == 0 => root.y = v,
                    Channel::ZPosition if j == 0 => root.z = v,
                    Channel::XRotation => q *= Quat::from_rotation_x(v.to_radians()),
                    Channel::YRotation => q *= Quat::from_rotation_y(v.to_radians()),
                    Channel::ZRotation => q *= Quat::from_rotation_z(v.to_radians()),
                    _ => {}
                }
            }
            rots.push(q.normalize());
        }
        Ok((root, rots))
    }

    /// World rotation and position of every file joint at a frame (file units).
    pub fn world(&self, frame: usize) -> Result<Vec<glam::Affine3A>> {
        let (root, rots) = self.frame(frame)?;
        // The root's channels give its position; FK adds the root offset again.
        let j0 = self.skeleton.joints()[0].offset;
        Ok(self.skeleton.forward_kinematics(root - j0, Quat::IDENTITY, &rots))
    }

    /// Rest bone direction of joint `j` (towards its first child or end site).
    pub fn rest_direction(&self, j: usize) -> Vec3 {
        self.tips.get(j).copied().unwrap_or(Vec3::ZERO)
    }
}

/// Maps a BVH skeleton onto the canonical one.
#[derive(Debug, Clone)]
pub struct Retarget {
    /// For each canonical bone, the file joint driving it.
    source: [Option<usize>; BONE_COUNT],
    /// Rest alignment per canonical bone: maps the canonical rest bone direction onto the
    /// file's rest bone direction.
    align: [Quat; BONE_COUNT],
    /// File units → metres.
    scale: f32,
    /// The canonical hips offset from the figure's origin.
    hips_offset: Vec3,
}

impl Retarget {
    /// Builds the map from CMU joint names; `directions` are the canonical rest bone
    /// directions and `hips_height` the canonical hips height (metres), which sets the unit
    /// scale. Fails when the limbs the avatar needs are missing.
    pub fn cmu(clip: &BvhClip, directions: &[Vec3; BONE_COUNT], hips_height: f32) -> Result<Self> {
        let mut source = [None; BONE_COUNT];
        for (j, joint) in clip.skeleton().joints().iter().enumerate() {
            if let Some(b) = Bone::from_bvh_name(&joint.name) {
                source[b.index()].get_or_insert(j);
            }
        }
        let required = [
            Bone::Hips,
            Bone::LeftUpperArm,
            Bone::LeftLowerArm,
            Bone::RightUpperArm,
            Bone::RightLowerArm,
            Bone::LeftUpperLeg,
            Bone::LeftLowerLeg,
            Bone::RightUpperLeg,
            Bone::RightLowerLeg,
            Bone::Head,
        ];
        let missing: Vec<String> =
            required.iter().filter(|b| source[b.index()].is_none()).map(|b| b.name().to_string()).collect();
        if !missing.is_empty() {
            return Err(AvatarError::MissingJoints(missing));
        }
        let mut align = [Quat::IDENTITY; BONE_COUNT];
        for b in ALL {
            if let Some(j) = source[b.index()] {
                let (from, to) = (directions[b.index()], clip.rest_direction(j));
                if from.length_squared() > 1e-12 && to.length_squared() > 1e-12 && b != Bone::Hips {
                    align[b.index()] = Quat::from_rotation_arc(from.normalize(), to.normalize());
                }
            }
        }
        // Hips height of the file: the lowest rest joint below the root.
        let rest = clip.skeleton().forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &[]);
        let lowest = rest.iter().map(|t| t.translation.y).fold(0.0f32, f32::min);
        let scale = if lowest < -1e-6 { hips_height / -lowest } else { 0.01 };
        Ok(Retarget { source, align, scale, hips_offset: Vec3::Y * hips_height })
    }

    /// File units → metres.
    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// The canonical pose at a frame of the clip.
    pub fn pose(&self, clip: &BvhClip, frame: usize) -> Result<Pose> {
        let world = clip.world(frame)?;
        let rot = |j: usize| Quat::from_mat3a(&world[j].matrix3).normalize();
        // World rotation delta of each canonical bone (an unmapped bone follows its parent).
        let mut delta = [Quat::IDENTITY; BONE_COUNT];
        for b in ALL {
            delta[b.index()] = match (self.source[b.index()], b.parent()) {
                (Some(j), _) => rot(j) * self.align[b.index()],
                (None, Some(p)) => delta[p.index()],
                (None, None) => Quat::IDENTITY,
            };
        }
        let mut pose = Pose::default();
        let hips = self.source[Bone::Hips.index()].unwrap_or(0);
        pose.root_rotation = delta[Bone::Hips.index()];
        // Put the canonical hips where the clip's hips are (scaled to metres).
        let clip_hips = Vec3::from(world[hips].translation) * self.scale;
        pose.root_position = clip_hips - pose.root_rotation * self.hips_offset;
        for b in ALL.iter().skip(1) {
            let parent = b.parent().map_or(Quat::IDENTITY, |p| delta[p.index()]);
            pose.rotations[b.index()] = (parent.inverse() * delta[b.index()]).normalize();
        }
        Ok(pose)
    }

    /// The canonical pose at time `t` seconds (looping), interpolating between frames.
    pub fn pose_at_time(&self, clip: &BvhClip, t: f32) -> Result<Pose> {
        let n = clip.frame_count();
        if n == 0 {
            return Err(AvatarError::FrameOutOfRange { frame: 0, count: 0 });
        }
        let f = if t.is_finite() { (t / clip.frame_time()).rem_euclid(n as f32) } else { 0.0 };
        let (i, a) = (f.floor() as usize % n, f.fract());
        let (p, q) = (self.pose(clip, i)?, self.pose(clip, (i + 1) % n)?);
        let mut out = p;
        out.root_position = p.root_position.lerp(q.root_position, a);
        out.root_rotation = p.root_rotation.slerp(q.root_rotation, a);
        for k in 0..BONE_COUNT {
            out.rotations[k] = p.rotations[k].slerp(q.rotations[k], a);
        }
        Ok(out)
    }
}
