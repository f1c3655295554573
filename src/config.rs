//! Settings persisted between runs: `config.toml` in the user's config directory
//! (`$XDG_CONFIG_HOME/vistel/`, usually `~/.config/vistel/`), or the file `VISTEL_CONFIG`
//! names. `vistel join` takes what its flags leave unset from here; `vistel config` shows,
//! sets and clears values.

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// What is remembered. Every field is optional: unset means the built-in default.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    /// Your display name.
    pub name: Option<String>,
    /// The server, `host:port`.
    pub server: Option<String>,
    /// The room.
    pub room: Option<String>,
    /// The server's certificate fingerprint (as `vistel server` prints it).
    pub fingerprint: Option<String>,
    /// Where your pose comes from: `gestures`, `vmc[:port]` or a BVH file.
    pub motion: Option<String>,
    /// Your avatar: `procedural`, a body description file, or a glTF figure.
    pub avatar: Option<String>,
    /// Poses sent per second (1–120).
    pub hz: Option<u32>,
    /// Stereo layout of the view (mono, sbs, sbs-half, top-bottom, anaglyph, interleaved).
    pub stereo: Option<String>,
    /// Inter-pupillary distance, metres (0–0.2).
    pub ipd: Option<f32>,
    /// Physical screen width, metres.
    pub screen_width: Option<f32>,
    /// Viewer distance from the screen, metres.
    pub viewer_distance: Option<f32>,
    /// Off-axis eye frusta through the physical screen (`true`), or parallel axes.
    pub off_axis: Option<bool>,
}

/// The keys `vistel config set` accepts, in file order.
pub const KEYS: [&str; 12] = [
    "name",
    "server",
    "room",
    "fingerprint",
    "motion",
    "avatar",
    "hz",
    "stereo",
    "ipd",
    "screen_width",
    "viewer_distance",
    "off_axis",
];

impl Settings {
    /// Sets `key` from its text form, checking the value.
    pub fn set(&mut self, key: &str, value: &str) -> Result<()> {
        let number = |what: &str, lo: f32, hi: f32| -> Result<f32> {
            let v: f32 = value.trim().parse().with_context(|| format!("{what}: `{value}` is not a number"))?;
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                bail!("{what}: {v} is outside {lo}..={hi}");
            }
            Ok(v)
        };
        let text = || -> Result<Option<String>> {
            if value.trim().is_empty() {
                bail!("{key}: give a value (use `vistel config unset {key}` to clear it)");
            }
            Ok(Some(value.trim().to_string()))
        };
        match key {
            "name" => self.name = text()?,
            "server" => self.server = text()?,
            "room" => self.room = text()?,
            "fingerprint" => self.fingerprint = text()?,
            "motion" => {
                value.trim().parse::<vistel::live::MotionSpec>().map_err(|e| anyhow::anyhow!("motion: {e}"))?;
                self.motion = text()?;
            }
            "avatar" => self.avatar = text()?,
            "hz" => self.hz = Some(number("hz", 1.0, 120.0)?.round() as u32),
            "stereo" => {
                value.parse::<vistel_gpu::StereoMode>().map_err(|e| anyhow::anyhow!("stereo: {e}"))?;
                self.stereo = text()?;
            }
            "ipd" => self.ipd = Some(number("ipd", 0.0, 0.2)?),
            "screen_width" => self.screen_width = Some(number("screen_width", 0.01, 20.0)?),
            "viewer_distance" => self.viewer_distance = Some(number("viewer_distance", 0.05, 50.0)?),
            "off_axis" => {
                self.off_axis = Some(match value.trim() {
                    "true" | "yes" | "on" => true,
                    "false" | "no" | "off" => false,
                    other => bail!("off_axis: `{other}` is not true or false"),
                })
            }
            _ => bail!("unknown setting `{key}`; the settings are: {}", KEYS.join(", ")),
        }
        Ok(())
    }

    /// Clears `key`.
    pub fn unset(&mut self, key: &str) -> Result<()> {
        if !KEYS.contains(&key) {
            bail!("unknown setting `{key}`; the settings are: {}", KEYS.join(", "));
        }
        let mut table = toml::Table::try_from(&*self)?;
        table.remove(key);
        *self = table.try_into()?;
        Ok(())
    }

    /// Checks every value as [`Settings::set`] would (a hand-edited file may hold anything).
    fn validate(&self, path: &Path) -> Result<()> {
        let mut copy = Settings::default();
        let table = toml::Table::try_from(self)?;
        for (k, v) in &table {
            let v = match v {
                toml::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            copy.set(k, &v).with_context(|| format!("in {}", path.display()))?;
        }
        Ok(())
    }
}

/// Where the settings live: `VISTEL_CONFIG`, else `<config dir>/vistel/config.toml`.
pub fn path() -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("VISTEL_CONFIG").filter(|p| !p.is_empty()) {
        return Ok(PathBuf::from(p));
    }
    let dir =
        dirs::config_dir().context("no config directory (set HOME or XDG_CONFIG_HOME, or VISTEL_CONFIG to a file)")?;
    Ok(dir.join("vistel").join("config.toml"))
}

/// Reads the settings; a missing file is the defaults.
pub fn load() -> Result<Settings> {
    let path = path()?;
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Settings::default()),
        Err(e) => return Err(e).with_context(|| format!("reading the settings {}", path.display())),
    };
    let s: Settings = toml::from_str(&text).with_context(|| {
        format!("the settings file {} is not valid (fix or delete it; `vistel config path` shows it)", path.display())
    })?;
    s.validate(&path)?;
    Ok(s)
}

/// Writes the settings, creating the directory.
pub fn save(s: &Settings) -> Result<PathBuf> {
    let path = path()?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = format!("# vistel settings (`vistel config --help`)\n{}", toml::to_string(s)?);
    std::fs::write(&path, text).with_context(|| format!("writing the settings {}", path.display()))?;
    Ok(path)
}

/// Options of `vistel config`.
#[derive(Debug, Args)]
pub struct ConfigArgs {
    #[command(subcommand)]
    action: Action,
}

#[derive(Debug, Subcommand)]
enum Action {
    /// Print the settings file (TOML).
    Show,
    /// Print where the settings file is.
    Path,
    /// Remember a setting: name, server, room, fingerprint, motion, avatar, hz, stereo, ipd,
    /// screen_width, viewer_distance, off_axis.
    Set {
        /// The setting.
        key: String,
        /// Its value.
        value: String,
    },
    /// Forget a setting (back to the built-in default).
    Unset {
        /// The setting.
        key: String,
    },
}

/// `vistel config`.
pub fn run(args: &ConfigArgs) -> Result<()> {
    match &args.action {
        Action::Show => print!("{}", toml::to_string(&load()?)?),
        Action::Path => println!("{}", path()?.display()),
        Action::Set { key, value } => {
            let mut s = load()?;
            s.set(key, value)?;
            println!("{key} saved in {}", save(&s)?.display());
        }
        Action::Unset { key } => {
            let mut s = load()?;
            s.unset(key)?;
            println!("{key} cleared in {}", save(&s)?.display());
        }
    }
    Ok(())
}

/// The stereo settings remembered (defaults where none are), for the window.
pub fn stereo_settings(s: &Settings) -> vistel::ui::StereoSettings {
    let mut out = vistel::ui::StereoSettings::default();
    if let Some(m) = s.stereo.as_deref().and_then(|m| m.parse().ok()) {
        out.mode = m;
    }
    if let Some(ipd) = s.ipd {
        out.ipd_mm = ipd * 1e3;
    }
    if let Some(w) = s.screen_width {
        out.screen_width_m = w;
    }
    if let Some(d) = s.viewer_distance {
        out.viewer_distance_m = d;
    }
    if let Some(o) = s.off_axis {
        out.off_axis = o;
    }
    out
}

/// Where our pose comes from: the flag if given, else the `motion` setting, else gestures.
pub fn motion(flag: Option<&str>, s: &Settings) -> Result<vistel::live::MotionSpec> {
    flag.or(s.motion.as_deref()).unwrap_or("gestures").parse().map_err(anyhow::Error::msg)
}

/// The avatar to use: the flag if given, else the `avatar` setting, else the preset.
pub fn avatar(flag: Option<&str>, s: &Settings) -> String {
    flag.map(str::to_string).or(s.avatar.clone()).unwrap_or_else(|| vistel::mesher::DEFAULT_AVATAR.into())
}

/// `s` with what a join from the window's dialog used (never the token: it is a secret
/// and expires).
pub fn with_join(mut s: Settings, form: &vistel::ui::JoinForm) -> Settings {
    let keep = |v: &str| Some(v.trim().to_string()).filter(|v| !v.is_empty());
    s.server = keep(&form.server).or(s.server);
    s.room = keep(&form.room).or(s.room);
    s.name = keep(&form.name).or(s.name);
    s.fingerprint = keep(&form.fingerprint).or(s.fingerprint);
    s.motion = keep(&form.motion).or(s.motion);
    s.avatar = keep(&form.avatar).or(s.avatar);
    s
}

/// `s` with the window's stereo settings.
pub fn with_stereo(mut s: Settings, st: &vistel::ui::StereoSettings) -> Settings {
    s.stereo = Some(st.mode.name().to_string());
    s.ipd = Some(st.ipd_mm / 1e3);
    s.screen_width = Some(st.screen_width_m);
    s.viewer_distance = Some(st.viewer_distance_m);
    s.off_axis = Some(st.off_axis);
    s
}

/// Loads, changes and saves the settings; a failure is logged, not fatal (the meeting
/// goes on without remembering).
pub fn remember(change: impl FnOnce(Settings) -> Settings) {
    let result = load().and_then(|s| {
        let s = change(s);
        s.validate(&path()?)?;
        save(&s)
    });
    match result {
        Ok(p) => tracing::info!("settings saved in {}", p.display()),
        Err(e) => eprintln!("warning: the settings were not saved: {e:#}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_checked_and_round_trip() {
        let mut s = Settings::default();
        s.set("room", "standup").expect("room");
        s.set("ipd", "0.065").expect("ipd");
        s.set("hz", "60").expect("hz");
        s.set("stereo", "anaglyph").expect("stereo");
        let back: Settings = toml::from_str(&toml::to_string(&s).expect("serializes")).expect("parses");
        assert_eq!(back, s);
        assert!(back.validate(Path::new("x")).is_ok());
        for (k, v, says) in [
            ("ipd", "wide", "not a number"),
            ("ipd", "0.5", "outside"),
            ("hz", "0", "outside"),
            ("stereo", "holo", "stereo"),
            ("room", "  ", "give a value"),
            ("off_axis", "maybe", "not true or false"),
            ("colour", "red", "unknown setting"),
        ] {
            let e = s.set(k, v).expect_err(k).to_string();
            assert!(e.contains(says), "{k}={v}: {e}");
        }
        s.set("avatar", "procedural").expect("avatar");
        s.unset("room").expect("unset");
        assert_eq!(s.room, None);
        assert!(s.unset("colour").is_err());
    }

    #[test]
    fn hand_edited_values_are_checked_on_load() {
        let bad: Settings = toml::from_str("ipd = 3.0").expect("parses as TOML");
        let e = format!("{:#}", bad.validate(Path::new("/home/x/config.toml")).expect_err("out of range"));
        assert!(e.contains("/home/x/config.toml") && e.contains("ipd"), "{e}");
        assert!(toml::from_str::<Settings>("colour = 'red'").is_err(), "unknown keys are refused");
    }

    #[test]
    fn the_window_remembers_its_join_and_stereo_settings_but_not_the_token() {
        let form = vistel::ui::JoinForm {
            server: " example.org:4433 ".into(),
            room: "standup".into(),
            name: "Ada".into(),
            token: "secret".into(),
            fingerprint: "ab:cd".into(),
            motion: "vmc:39540".into(),
            avatar: String::new(),
            ..Default::default()
        };
        let before = Settings { avatar: Some("me.toml".into()), hz: Some(60), ..Default::default() };
        let s = with_join(before, &form);
        assert_eq!(s.server.as_deref(), Some("example.org:4433"));
        assert_eq!((s.room.as_deref(), s.name.as_deref()), (Some("standup"), Some("Ada")));
        assert_eq!(s.motion.as_deref(), Some("vmc:39540"));
        assert_eq!(s.avatar.as_deref(), Some("me.toml"), "an empty field keeps what was remembered");
        assert_eq!(s.hz, Some(60));
        assert!(!toml::to_string(&s).expect("serializes").contains("secret"));
        let st = vistel::ui::StereoSettings {
            mode: vistel_gpu::StereoMode::Anaglyph,
            ipd_mm: 58.0,
            off_axis: false,
            ..Default::default()
        };
        let s = with_stereo(s, &st);
        assert!(s.validate(Path::new("x")).is_ok());
        let back = stereo_settings(&s);
        assert_eq!(back.mode, st.mode);
        assert!((back.ipd_mm - 58.0).abs() < 1e-3);
        assert!(!back.off_axis);
        assert_eq!(avatar(None, &s), "me.toml");
        assert_eq!(avatar(Some("procedural"), &s), "procedural");
        assert_eq!(avatar(None, &Settings::default()), vistel::mesher::DEFAULT_AVATAR);
    }
}
