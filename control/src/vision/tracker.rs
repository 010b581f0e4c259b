//! Tracking the marker from frame to frame (see [`MarkerTracker`]).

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
    /// Whether to refine the expected corners directly first ([`Search::Prediction`]) when they
    /// are expected within 3 px (default: true).
    pub refine_expected_corners: bool,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            margin_fraction: 0.25,
            min_margin_px: 16.0,
            max_missed_frames: 5,
            max_region_fraction: 0.6,
            refine_expected_corners: true,
        }
    }
}

/// Where the last [`MarkerTracker::track`] looked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// The expected corners, refined directly (no candidate search), and the marker was found.
    Prediction,
    /// The region of interest (after the expected corners failed, if they were tried), and the
    /// marker was found there.
    Region(Region),
    /// The whole frame, after the region of interest failed.
    FullFrameAfterRegion(Region),
    /// The whole frame only (nothing to predict from, or a region too large to be worth it).
    FullFrame,
}

/// A stateful detector for a video stream: it looks where the marker should be first, the
/// whole frame only when that fails.
///
/// The squares' corners are expected where the previous detection was, moved by the last
/// frame-to-frame displacement, or where the four points the servo loop predicts with
/// [`MarkerTracker::set_prediction`] put them. Three searches, in turn, until one finds the
/// marker (each checked by the same layout test as [`detect`]):
///
/// 1. [`Search::Prediction`]: when the expected corners are within about 3 px (the last
///    displacement was small, or the loop predicted), the edges are refined from them directly,
///    with no candidate search at all;
/// 2. [`Search::Region`]: candidates are searched in a region of interest, the bounding box of
///    the expected corners grown by a margin (a fraction of the marker's image size, at least
///    [`TrackerConfig::min_margin_px`], plus the last displacement again, and more for each
///    frame the marker was missed), at the scale the expected square size allows;
/// 3. [`Search::FullFrameAfterRegion`]: the whole frame, as [`detect`].
///
/// Refinement always runs on the full image and to the same fixed point, so whichever search
/// found it, a detection is the one [`detect`] gives on the whole frame (to within the
/// refinement tolerance, about 0.005 px).
///
/// # Example
///
/// ```
/// use hvs_control::vision::{DetectorConfig, MarkerModel, MarkerTracker, Search};
///
/// let mut tracker = MarkerTracker::new(MarkerModel::default(), DetectorConfig::default());
/// let blank = image::GrayImage::from_pixel(640, 480, image::Luma([200]));
/// assert!(tracker.track(&blank).is_err());
/// assert_eq!(tracker.last_search(), Some(Search::FullFrame));
/// ```
#[derive(Debug, Clone)]
pub struct MarkerTracker {
    marker: MarkerModel,
    detector: DetectorConfig,
    config: TrackerConfig,
    last: Option<MarkerDetection>,
    /// Mean displacement of the centres (px) between the last two frames, when both found the
    /// marker.
    velocity: Option<Vector2<f64>>,
    /// How much that displacement changed from the one before (px), when the last three frames
    /// found the marker.
    velocity_change: Option<f64>,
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
            velocity: None,
            velocity_change: None,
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
        self.velocity = None;
        self.velocity_change = None;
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

    /// Where the next frame's 16 corners are expected (squares and corners in marker order),
    /// and about how far off that may be (px); `None` when there is nothing to predict from.
    pub fn expected_corners(&self) -> Option<([[Vector2<f64>; 4]; 4], f64)> {
        let (corners, error) = match (&self.prediction, &self.last) {
            (Some(p), _) => {
                let h = homography::fit(&self.marker.centres, p)?;
                let corners: [[Vector2<f64>; 4]; 4] = std::array::from_fn(|s| {
                    self.marker
                        .square_corners(s)
                        .map(|m| homography::apply(&h, &m))
                });
                (corners, 1.5)
            }
            // Constant velocity: off by about the last change in velocity, or, not knowing it,
            // the velocity itself (nothing known: as if still).
            (None, Some(last)) => {
                let v = self.velocity.unwrap_or_else(Vector2::zeros);
                (
                    last.corners.map(|q| q.map(|c| c + v)),
                    1.0 + self.velocity_change.unwrap_or(v.norm()),
                )
            }
            (None, None) => return None,
        };
        corners
            .iter()
            .flatten()
            .all(finite)
            .then_some((corners, error))
    }

    /// The region the next frame of `width` x `height` would be searched in, if its expected
    /// corners fail, and the square side expected there (px); `None` when there is nothing to
    /// predict from.
    pub fn next_region(&self, width: u32, height: u32) -> Option<(Region, f64)> {
        let (expected, _) = self.expected_corners()?;
        let corners: Vec<Vector2<f64>> = expected.iter().flatten().copied().collect();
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
            + self.velocity.map_or(0.0, |v| v.norm());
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

    /// Finds the marker in the next frame: from the expected corners, in the region of
    /// interest, then in the whole frame. Never panics, whatever the image.
    pub fn track(&mut self, img: &GrayImage) -> Result<MarkerDetection, NotFound> {
        let region = self.next_region(img.width(), img.height());
        let expected = self.expected_corners();
        self.prediction = None;
        let blur = self.last.as_ref().map_or(1.0, |d| d.blur_px);
        if let Some((corners, _)) = expected
            .filter(|(_, e)| *e <= 3.0)
            .filter(|_| self.config.refine_expected_corners)
            && img.width() >= 16
            && img.height() >= 16
            && let Some(found) =
                detector::refine_prediction(img, &self.marker, &self.detector, &corners, blur)
        {
            self.last_search = Some(Search::Prediction);
            self.update(Ok(&found));
            return Ok(found);
        }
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
        self.update(result.as_ref());
        result
    }

    fn update(&mut self, result: Result<&MarkerDetection, &NotFound>) {
        match result {
            Ok(found) => {
                let velocity = match (&self.last, self.missed) {
                    (Some(last), 0) => Some(mean(&found.points) - mean(&last.points)),
                    _ => None,
                };
                self.velocity_change = match (velocity, self.velocity) {
                    (Some(now), Some(before)) => Some((now - before).norm()),
                    _ => None,
                };
                self.velocity = velocity;
                self.last = Some(found.clone());
                self.missed = 0;
            }
            Err(_) => {
                self.missed += 1;
                self.velocity = None;
                self.velocity_change = None;
                if self.missed > self.config.max_missed_frames {
                    self.last = None;
                    self.missed = 0;
                }
            }
        }
    }
}
