//! Percentiles and per-stage series of the frame-timing harness.

use serde_json::{Value, json};

/// Samples of one quantity over the measured frames (milliseconds, or a count).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series(pub Vec<f64>);

impl Series {
    /// Adds a sample.
    pub fn push(&mut self, v: f64) {
        self.0.push(v);
    }

    /// The `p`-quantile (0 ≤ p ≤ 1) by the nearest-rank method on the sorted samples; NaN
    /// when empty.
    pub fn percentile(&self, p: f64) -> f64 {
        if self.0.is_empty() {
            return f64::NAN;
        }
        let mut v = self.0.clone();
        v.sort_by(f64::total_cmp);
        let rank = (p.clamp(0.0, 1.0) * v.len() as f64).ceil() as usize;
        v[rank.clamp(1, v.len()) - 1]
    }

    /// Arithmetic mean; NaN when empty.
    pub fn mean(&self) -> f64 {
        self.0.iter().sum::<f64>() / self.0.len() as f64
    }

    /// `{p50, p95, p99, mean}` as JSON.
    pub fn summary(&self) -> Value {
        json!({
            "p50": round(self.percentile(0.5)),
            "p95": round(self.percentile(0.95)),
            "p99": round(self.percentile(0.99)),
            "mean": round(self.mean()),
        })
    }
}

/// Three decimals are plenty for milliseconds; keeps the JSON readable. NaN becomes null.
pub fn round(v: f64) -> Value {
    if v.is_finite() { json!((v * 1000.0).round() / 1000.0) } else { Value::Null }
}

/// The stages of a frame, in order.
pub const STAGES: [&str; 8] = ["pose", "field", "surface", "simplify", "upload", "render", "compose", "readback"];

/// Index of stage `name` in [`STAGES`] (names are the constants above; 0 otherwise).
fn stage_index(name: &str) -> usize {
    STAGES.iter().position(|s| *s == name).unwrap_or(0)
}

/// Per-frame timings of one method.
#[derive(Debug, Clone, Default)]
pub struct MethodRun {
    /// Whole frame, wall clock.
    pub frame: Series,
    /// One series per entry of [`STAGES`].
    pub stages: [Series; STAGES.len()],
    /// Triangles drawn for the participants.
    pub triangles: Series,
    /// Cells of the grids polygonized (polygonizing methods; the region grids' whole boxes).
    pub cells: Series,
    /// Grid points where the field was sampled (polygonizing methods; a region grid samples
    /// only near its region, the naive grid everywhere; every attempt counted).
    pub points: Series,
    /// Seams left unmatched by the region polygonizer, summed over frames.
    pub unmatched_seams: usize,
    /// Polygonization attempts per participant and frame (region polygonizer; 1 is best).
    pub attempts: Series,
    /// Region grids asked for, and of them surfaces kept from the frame before
    /// (`vistel_polygonize::ReusedSurfaces`), summed over frames.
    pub reused: (u64, u64),
    /// Participant-frames at each level of detail (`vistel::lod::STEPS`).
    pub levels: [usize; vistel::lod::STEPS.len()],
    /// Frames whose static room came from the renderer's room layer
    /// (`vistel_gpu::RoomDraw::LayerReused`).
    pub layer_frames: usize,
}

impl MethodRun {
    /// The series of stage `name`.
    pub fn stage(&self, name: &str) -> &Series {
        &self.stages[stage_index(name)]
    }

    /// Adds a sample to stage `name`.
    pub fn push_stage(&mut self, name: &str, v: f64) {
        self.stages[stage_index(name)].push(v);
    }

    /// Field evaluation plus surface, per frame: the polygonization (or skinning) cost.
    pub fn geometry(&self) -> Series {
        Series(self.stage("field").0.iter().zip(&self.stage("surface").0).map(|(a, b)| a + b).collect())
    }

    /// Field, surface and the collapse for drawing, per frame: everything that makes the
    /// skins as drawn (with `--collapse` the shading of the kept vertices is in the collapse's
    /// stage, so `geometry` alone leaves it out).
    pub fn skins(&self) -> Series {
        Series(self.geometry().0.iter().zip(&self.stage("simplify").0).map(|(a, b)| a + b).collect())
    }

    /// The method's results as JSON.
    pub fn to_json(&self) -> Value {
        let stages: serde_json::Map<String, Value> =
            STAGES.iter().zip(&self.stages).map(|(n, s)| (n.to_string(), s.summary())).collect();
        json!({
            "frame_ms": self.frame.summary(),
            "stages_ms": stages,
            "geometry_ms": self.geometry().summary(),
            "skins_ms": self.skins().summary(),
            "triangles": round(self.triangles.mean()),
            "cells": round(self.cells.mean()),
            "points_sampled": round(self.points.mean()),
            "unmatched_seams": self.unmatched_seams,
            "attempts": round(self.attempts.mean()),
            "region_grids": self.reused.0,
            "region_grids_reused": self.reused.1,
            "participant_frames_per_level": self.levels,
            "room_layer_frames": self.layer_frames,
            "frames_ms": self.frame.0.iter().map(|&v| round(v)).collect::<Vec<_>>(),
        })
    }
}

/// `a / b` as JSON (null when either is not a positive finite number).
pub fn ratio(a: f64, b: f64) -> Value {
    if a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0 { round(a / b) } else { Value::Null }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let s = Series((1..=100).rev().map(f64::from).collect());
        assert_eq!(s.percentile(0.5), 50.0);
        assert_eq!(s.percentile(0.95), 95.0);
        assert_eq!(s.percentile(0.99), 99.0);
        assert_eq!(s.percentile(1.0), 100.0);
        assert_eq!(s.percentile(0.0), 1.0);
        assert_eq!(s.mean(), 50.5);
        let one = Series(vec![7.0]);
        assert_eq!((one.percentile(0.5), one.percentile(0.99)), (7.0, 7.0));
        assert!(Series::default().percentile(0.5).is_nan());
        assert_eq!(Series::default().summary()["p50"], Value::Null);
    }

    #[test]
    fn ratios_refuse_what_is_not_a_time() {
        assert_eq!(ratio(3.0, 2.0), json!(1.5));
        assert_eq!(ratio(1.0, 0.0), Value::Null);
        assert_eq!(ratio(f64::NAN, 1.0), Value::Null);
    }

    #[test]
    fn geometry_adds_field_and_surface() {
        let mut m = MethodRun::default();
        m.stages[1] = Series(vec![1.0, 2.0]);
        m.stages[2] = Series(vec![10.0, 20.0]);
        assert_eq!(m.geometry(), Series(vec![11.0, 22.0]));
        let j = m.to_json();
        assert_eq!(j["geometry_ms"]["p50"], json!(11.0));
        m.stages[3] = Series(vec![100.0, 200.0]);
        assert_eq!(m.skins(), Series(vec![111.0, 222.0]));
        assert_eq!(m.to_json()["skins_ms"]["p99"], json!(222.0));
        assert_eq!(j["stages_ms"]["surface"]["p99"], json!(20.0));
    }
}
