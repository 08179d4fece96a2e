//! Adaptive render quality: holds a frame-time target by drawing the slices at a lower
//! resolution (stretched over the window by its blit) and fewer of them.
//!
//! One level, 0 (cheapest) to 1 (full quality), sets both: the render scale and the share
//! of the slices each fall geometrically from 1 at level 1 to their floors at level 0
//! ([`MIN_RENDER_SCALE`], [`MIN_SLICES`]), so the level is the logarithm of the work, and a
//! frame that costs `r` times the target asks for a step of `ln r` in it. Steps are damped
//! and limited per frame, and a band below the target changes nothing, so the picture does
//! not flicker between two levels.

pub use crate::render::MIN_RENDER_SCALE;

/// Fewest slices the adaptive quality draws (fewer than the panel's count only).
pub const MIN_SLICES: u32 = 32;
/// Frame time the viewer holds by default, ms (30 fps).
pub const DEFAULT_TARGET_MS: f32 = 33.0;
/// Largest rise of the level in one frame.
const MAX_STEP: f32 = 0.04;
/// Largest fall of the level in one frame: a frame far past the target comes down fast
/// (the first frames of a slow machine), where a rise is slow, so as not to overshoot.
const MAX_FALL: f32 = 0.25;
/// Share of the step towards the level the last frame time asks for, per frame.
const GAIN: f32 = 0.35;
/// Frame times between this share of the target and the target keep the level.
const BAND: f32 = 0.8;
/// Weight of the newest frame time in the smoothed one.
const SMOOTHING: f32 = 0.25;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveQuality {
    /// Off: full quality always.
    pub on: bool,
    /// The frame time to hold, ms.
    pub target_ms: f32,
    level: f32,
    smoothed_ms: Option<f32>,
}

impl Default for AdaptiveQuality {
    fn default() -> Self {
        Self {
            on: true,
            target_ms: DEFAULT_TARGET_MS,
            level: 1.0,
            smoothed_ms: None,
        }
    }
}

impl AdaptiveQuality {
    /// Adapting, from the lowest level: a software GPU's first frames at full quality cost
    /// it seconds; the level climbs from there while frames are cheap.
    pub fn from_lowest() -> Self {
        Self {
            level: 0.0,
            ..Self::default()
        }
    }

    /// Full quality, not adapting.
    pub fn off() -> Self {
        Self {
            on: false,
            ..Self::default()
        }
    }

    /// 0 (the floors) to 1 (full quality).
    pub fn level(&self) -> f32 {
        if self.on { self.level } else { 1.0 }
    }

    /// The frame time the level follows (smoothed), ms.
    pub fn smoothed_ms(&self) -> Option<f32> {
        self.smoothed_ms
    }

    /// Share of the window's width and height the slices are drawn at.
    pub fn render_scale(&self) -> f32 {
        MIN_RENDER_SCALE.powf(1.0 - self.level())
    }

    /// Slices to draw when the panel asks for `max` (never below [`MIN_SLICES`], nor above
    /// `max`).
    pub fn slices(&self, max: u32) -> u32 {
        let floor = MIN_SLICES.min(max).max(1);
        let share = (floor as f32 / max.max(1) as f32).powf(1.0 - self.level());
        ((max as f32 * share).round() as u32).clamp(floor, max.max(1))
    }

    /// Takes the wall time of the frame just drawn, ms, and sets the next frame's level.
    pub fn update(&mut self, frame_ms: f32) {
        if !frame_ms.is_finite() || frame_ms <= 0.0 {
            return;
        }
        let smoothed = match self.smoothed_ms {
            Some(s) => s + SMOOTHING * (frame_ms - s),
            None => frame_ms,
        };
        self.smoothed_ms = Some(smoothed);
        if !self.on {
            self.level = 1.0;
            return;
        }
        let target = self.target_ms.max(1.0);
        if (BAND * target..=target).contains(&smoothed) {
            return;
        }
        // Over the level's range the work falls by a factor `e^range` (at the viewer's 96
        // slices; only the gain depends on it).
        let range = -(MIN_RENDER_SCALE * MIN_RENDER_SCALE * MIN_SLICES as f32 / 96.0).ln();
        let wanted = (target * if smoothed > target { 1.0 } else { BAND } / smoothed).ln() / range;
        let step = (GAIN * wanted).clamp(-MAX_FALL, MAX_STEP);
        self.level = (self.level + step).clamp(0.0, 1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame's cost on a machine whose volume pass costs `full_ms` at full quality, plus
    /// `fixed_ms` that no level changes.
    fn cost(q: &AdaptiveQuality, fixed_ms: f32, full_ms: f32) -> f32 {
        let s = q.render_scale();
        fixed_ms + full_ms * s * s * q.slices(96) as f32 / 96.0
    }

    #[test]
    fn the_level_settles_under_the_target_and_stays() {
        let mut q = AdaptiveQuality::default();
        let mut levels = Vec::new();
        for _ in 0..400 {
            let ms = cost(&q, 8.0, 180.0);
            q.update(ms);
            levels.push(q.level());
        }
        let last = cost(&q, 8.0, 180.0);
        assert!(last <= q.target_ms, "frame {last} ms past the target");
        assert!(
            last >= 0.5 * q.target_ms,
            "frame {last} ms: far cheaper than it need be"
        );
        // Settled: the last 100 frames at one level (no flicker).
        let tail = &levels[300..];
        assert!(tail.iter().all(|&l| l == tail[0]), "{tail:?}");
    }

    #[test]
    fn the_scale_and_slices_stay_within_their_bounds_and_return_to_full_quality() {
        let mut q = AdaptiveQuality::default();
        for _ in 0..500 {
            q.update(1000.0);
            assert!((MIN_RENDER_SCALE..=1.0).contains(&q.render_scale()));
            assert!((MIN_SLICES..=96).contains(&q.slices(96)));
        }
        assert!((q.render_scale() - MIN_RENDER_SCALE).abs() < 1e-6);
        assert_eq!(q.slices(96), MIN_SLICES);
        // Cheap frames: back to full quality, one bounded step per frame.
        let mut prev = q.level();
        for _ in 0..500 {
            q.update(2.0);
            assert!(q.level() - prev <= MAX_STEP + 1e-6);
            prev = q.level();
        }
        assert_eq!(q.render_scale(), 1.0);
        assert_eq!(q.slices(96), 96);
        // A panel count under the floor is kept as it is.
        assert_eq!(q.slices(16), 16);
    }

    #[test]
    fn off_is_full_quality_whatever_the_frames_cost() {
        let mut q = AdaptiveQuality::off();
        for _ in 0..50 {
            q.update(500.0);
        }
        assert_eq!((q.render_scale(), q.slices(96)), (1.0, 96));
        q.update(f32::NAN);
        assert_eq!(q.level(), 1.0);
    }
}
