//! Tracking the marker from frame to frame: search a region of interest around where it should
//! be first, the whole frame only when that fails.
//!
//! The region is the bounding box of the squares' corners where they are expected (the previous
//! detection moved by the last frame-to-frame displacement, or the four points the servo loop
//! predicts with [`MarkerTracker::set_prediction`]), grown by a margin: a fraction of the
//! marker's image size, at least [`TrackerConfig::min_margin_px`], plus the last displacement
//! again, and more for each frame the marker was missed. Candidates are searched in the crop
//! (at the scale the expected square size allows) and refined on the full image, so a detection
//! from the region is the one [`detect`] would give on the whole frame (to within the 0.005 px
//! refinement tolerance).
//!
//! # Example
//!
//! ```
//! use hvs_control::vision::{DetectorConfig, MarkerModel, MarkerTracker, Search};
//!
//! let mut tracker = MarkerTracker::new(MarkerModel::default(), DetectorConfig::default());
//! let blank = image::GrayImage::from_pixel(640, 480, image::Luma([200]));
//! assert!(tracker.track(&blank).is_err());
//! assert_eq!(tracker.last_search(), Some(Search::FullFrame));
//! ```

use image::GrayImage;
use nalgebra::Vector2;

use super::detector::{self, DetectorConfig, MarkerDetection, NotFound, Region, detect};
use super::homography;
use super::marker::MarkerModel;

/// Settings of [`MarkerTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Margin around the expected corners, as a fraction of the larger side of their bounding
    /// box (default: 0.25).
    pub margin_fraction: f64,
    /// Smallest margin (px) (default: 16).
    pub min_margin_px: f64,
    /// Frames the marker may be missed before the tracker forgets where it was; each missed
    /// frame adds one more margin (default: 5).
    pub max_missed_frames: u32,
    /// Above this fraction of the frame's area, the region is not worth cropping and the whole
    /// frame is searched at once (default: 0.6).
    pub max_region_fraction: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            margin_fraction: 0.25,
            min_margin_px: 16.0,
            max_missed_frames: 5,
            max_region_fraction: 0.6,
        }
    }
}

/// Where the last [`MarkerTracker::track`] looked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// The region of interest only, and the marker was found there.
    Region(Region),
    /// The whole frame, after the region of interest failed.
    FullFrameAfterRegion(Region),
    /// The whole frame only (nothing to predict from, or a region too large to be worth it).
    FullFrame,
}

/// A stateful detector for a video stream. See the [module documentation](self).
#[derive(Debug, Clone)]
pub struct MarkerTracker {
    marker: MarkerModel,
    detector: DetectorConfig,
    config: TrackerConfig,
    last: Option<MarkerDetection>,
    /// Mean displacement of the centres (px) between the last two frames that found the marker,
    /// when they were consecutive.
    velocity: Vector2<f64>,
    missed: u32,
    prediction: Option<[Vector2<f64>; 4]>,
    last_search: Option<Search>,
}

fn mean(points: &[Vector2<f64>; 4]) -> Vector2<f64> {
    points.iter().sum::<Vector2<f64>>() / 4.0
}

fn finite(p: &Vector2<f64>) -> bool {
    p.x.is_finite() && p.y.is_finite()
}

impl MarkerTracker {
    /// A tracker with the default [`TrackerConfig`].
    pub fn new(marker: MarkerModel, detector: DetectorConfig) -> Self {
        Self::with_config(marker, detector, TrackerConfig::default())
    }

    /// A tracker with the given settings.
    pub fn with_config(
        marker: MarkerModel,
        detector: DetectorConfig,
        config: TrackerConfig,
    ) -> Self {
        Self {
            marker,
            detector,
            config,
            last: None,
            velocity: Vector2::zeros(),
            missed: 0,
            prediction: None,
            last_search: None,
        }
    }

    /// Where the next frame should show the four square centres (px, marker order), e.g. the
    /// previous detection moved by the camera's motion since. Used for the next
    /// [`track`](Self::track) only, instead of the tracker's own constant-velocity guess;
    /// ignored unless all four points are finite.
    pub fn set_prediction(&mut self, points: &[Vector2<f64>; 4]) {
        self.prediction = points.iter().all(finite).then_some(*points);
    }

    /// Forgets the previous detection and any prediction: the next frame is searched whole.
    pub fn reset(&mut self) {
        self.last = None;
        self.velocity = Vector2::zeros();
        self.missed = 0;
        self.prediction = None;
    }

    /// The last detection, if the marker was seen within the last
    /// [`TrackerConfig::max_missed_frames`] frames.
    pub fn last_detection(&self) -> Option<&MarkerDetection> {
        self.last.as_ref()
    }

    /// Where the last [`track`](Self::track) looked; `None` before the first frame.
    pub fn last_search(&self) -> Option<Search> {
        self.last_search
    }

    /// The region the next frame of `width` x `height` would be searched first, and the square
    /// side expected there (px); `None` when there is nothing to predict from.
    pub fn next_region(&self, width: u32, height: u32) -> Option<(Region, f64)> {
        let corners: Vec<Vector2<f64>> = match (&self.prediction, &self.last) {
            (Some(p), _) => {
                let h = homography::fit(&self.marker.centres, p)?;
                (0..4)
                    .flat_map(|s| self.marker.square_corners(s))
                    .map(|m| homography::apply(&h, &m))
                    .collect()
            }
            (None, Some(last)) => last.all_corners().map(|c| c + self.velocity).collect(),
            (None, None) => return None,
        };
        if !corners.iter().all(finite) {
            return None;
        }
        let (mut lo, mut hi) = (corners[0], corners[0]);
        for c in &corners {
            lo = lo.inf(c);
            hi = hi.sup(c);
        }
        let size = (hi - lo).max();
        let side = (0..4)
            .map(|s| {
                let q = &corners[4 * s..4 * s + 4];
                (0..4).map(|k| (q[(k + 1) % 4] - q[k]).norm()).sum::<f64>() / 4.0
            })
            .fold(f64::INFINITY, f64::min);
        let margin = (self.config.margin_fraction * size).max(self.config.min_margin_px)
            * f64::from(1 + self.missed)
            + self.velocity.norm();
        let region = Region::clipped(
            lo.x - margin,
            lo.y - margin,
            hi.x + margin + 1.0,
            hi.y + margin + 1.0,
            width,
            height,
        );
        (side.is_finite() && region.area() > 0).then_some((region, side))
    }

    /// Finds the marker in the next frame: in the region of interest first, then in the whole
    /// frame. Never panics, whatever the image.
    pub fn track(&mut self, img: &GrayImage) -> Result<MarkerDetection, NotFound> {
        let region = self.next_region(img.width(), img.height());
        self.prediction = None;
        let frame_area = u64::from(img.width()) * u64::from(img.height());
        let result = match region {
            Some((region, side))
                if (region.area() as f64)
                    <= self.config.max_region_fraction * frame_area as f64 =>
            {
                match detector::search(img, region, &self.marker, &self.detector, Some(side)) {
                    Ok(found) => {
                        self.last_search = Some(Search::Region(region));
                        Ok(found)
                    }
                    Err(_) => {
                        self.last_search = Some(Search::FullFrameAfterRegion(region));
                        detect(img, &self.marker, &self.detector)
                    }
                }
            }
            _ => {
                self.last_search = Some(Search::FullFrame);
                detect(img, &self.marker, &self.detector)
            }
        };
        match &result {
            Ok(found) => {
                self.velocity = match (&self.last, self.missed) {
                    (Some(last), 0) => mean(&found.points) - mean(&last.points),
                    _ => Vector2::zeros(),
                };
                self.last = Some(found.clone());
                self.missed = 0;
            }
            Err(_) => {
                self.missed += 1;
                self.velocity = Vector2::zeros();
                if self.missed > self.config.max_missed_frames {
                    self.last = None;
                    self.missed = 0;
                }
            }
        }
        result
    }
}
