//! A directory of recorded frames played back at its recorded rate: the camera of an offline
//! rerun of a real (or simulated) episode's vision.
//!
//! The directory holds PNG frames and `frames.csv`, one `file,stamp_s` line per frame (the
//! layout `hvs run --frames DIR` and `hvs robot --frames DIR` write). Frame `j` is due when the
//! session clock has run `stamp_j - stamp_0` seconds; [`Camera::latest_frame`] hands out the
//! newest due frame (frames that fell due together are skipped, as a live camera's driver
//! drops them), stamped on the session clock. Colour frames are turned to grey with the
//! renderer's luma (Rec. 709, as `image`'s `to_luma8`), so a saved simulated episode replays the
//! grey its detector saw to within a quantization step; grey PNGs are used as they are.

use std::path::{Path, PathBuf};
use std::time::Instant;

use hvs_control::camera::Intrinsics;
use hvs_control::distortion::Distortion;
use hvs_control::robot::{Camera, Frame};

/// The index file of a frame directory.
pub const FRAMES_INDEX: &str = "frames.csv";

/// Why a frame directory cannot be played.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FramesError {
    /// The index cannot be read.
    #[error("cannot read {path}: {message}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the system said.
        message: String,
    },
    /// A line of the index is not `file,stamp_s` with a usable stamp.
    #[error("{path}:{line}: {message}")]
    Index {
        /// The index file.
        path: PathBuf,
        /// The line (1-based).
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A frame that cannot be decoded, or whose size is not the intrinsics'.
    #[error("frame {path}: {message}")]
    Frame {
        /// The frame's file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Every frame was played and no new one will come.
    #[error("the recording {dir} ended: all {frames} frames were played ({duration_s:.2} s)")]
    Ended {
        /// The directory.
        dir: PathBuf,
        /// Its frames.
        frames: usize,
        /// From the first stamp to the last (s).
        duration_s: f64,
    },
}

/// One line of the index.
#[derive(Debug, Clone, PartialEq)]
struct Entry {
    path: PathBuf,
    /// Seconds after the first frame.
    offset_s: f64,
}

/// Recorded frames played back on a clock; implements [`Camera`].
#[derive(Debug)]
pub struct FramesCamera {
    dir: PathBuf,
    entries: Vec<Entry>,
    intrinsics: Intrinsics,
    distortion: Option<Distortion>,
    clock: Instant,
    /// The next entry not yet handed out.
    next: usize,
    /// Frames skipped because a newer one was due.
    skipped: usize,
    /// The playback time of the newest frame handed out (s).
    newest_secs: Option<f64>,
}

impl FramesCamera {
    /// Reads `dir/frames.csv` and checks that every frame it names exists; playback time runs
    /// from `clock`. Frames are decoded when they are due.
    pub fn open(dir: &Path, intrinsics: Intrinsics, clock: Instant) -> Result<Self, FramesError> {
        let entries = read_index(dir)?;
        Ok(Self {
            dir: dir.to_owned(),
            entries,
            intrinsics,
            distortion: None,
            clock,
            next: 0,
            skipped: 0,
            newest_secs: None,
        })
    }

    /// The frames' lens distortion (the servo loop undistorts the detected points).
    #[must_use]
    pub fn with_distortion(mut self, distortion: Option<Distortion>) -> Self {
        self.distortion = distortion;
        self
    }

    /// The number of frames in the recording.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the recording has no frames.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// From the first stamp to the last (s).
    pub fn duration_s(&self) -> f64 {
        self.entries.last().map_or(0.0, |e| e.offset_s)
    }

    /// Frames skipped so far because a newer one was already due.
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    /// The size of the recording's first frame (read from its header), to choose the
    /// intrinsics by before [`FramesCamera::open`].
    pub fn frame_size(dir: &Path) -> Result<(u32, u32), FramesError> {
        let first = &read_index(dir)?[0].path;
        image::image_dimensions(first).map_err(|e| FramesError::Frame {
            path: first.clone(),
            message: e.to_string(),
        })
    }

    /// The next frame of the recording whatever the clock (as fast as it can be read: an
    /// offline replay), `None` after the last.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, FramesError> {
        match self.entries.get(self.next) {
            None => Ok(None),
            Some(e) => self.frame_at(e.offset_s),
        }
    }

    /// The newest frame due at `elapsed_s` on the playback clock, `None` when none is newly due.
    pub fn frame_at(&mut self, elapsed_s: f64) -> Result<Option<Frame>, FramesError> {
        let due = self.entries[self.next..]
            .iter()
            .take_while(|e| e.offset_s <= elapsed_s)
            .count();
        if due == 0 {
            if self.next == self.entries.len() {
                return Err(FramesError::Ended {
                    dir: self.dir.clone(),
                    frames: self.entries.len(),
                    duration_s: self.duration_s(),
                });
            }
            return Ok(None);
        }
        let index = self.next + due - 1;
        self.skipped += due - 1;
        self.next = index + 1;
        let entry = &self.entries[index];
        let image = image::open(&entry.path)
            .map_err(|e| FramesError::Frame {
                path: entry.path.clone(),
                message: e.to_string(),
            })?
            .to_luma8();
        let (w, h) = image.dimensions();
        if (w, h) != (self.intrinsics.width, self.intrinsics.height) {
            return Err(FramesError::Frame {
                path: entry.path.clone(),
                message: format!(
                    "{w}x{h} pixels, but the camera's intrinsics are for {}x{}",
                    self.intrinsics.width, self.intrinsics.height
                ),
            });
        }
        self.newest_secs = Some(entry.offset_s);
        Ok(Some(Frame {
            stamp_secs: entry.offset_s,
            sequence: index as u64,
            image,
            colour: None,
        }))
    }
}

impl Camera for FramesCamera {
    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn distortion(&self) -> Option<Distortion> {
        self.distortion
    }

    /// The newest frame due on the playback clock; after the last one, a fault of kind
    /// [`hvs_control::FaultKind::Ended`].
    fn latest_frame(&mut self) -> hvs_control::Result<Option<Frame>> {
        let elapsed = self.clock.elapsed().as_secs_f64();
        self.frame_at(elapsed).map_err(|e| {
            let kind = match e {
                FramesError::Ended { .. } => hvs_control::FaultKind::Ended,
                _ => hvs_control::FaultKind::Other,
            };
            hvs_control::DeviceFault::new(
                hvs_control::DeviceKind::Camera,
                kind,
                "recorded frames",
                e.to_string(),
            )
            .into()
        })
    }

    fn driver(&self) -> String {
        format!("recorded frames {}", self.dir.display())
    }

    /// Since the newest frame handed out was due.
    fn newest_frame_age_secs(&self, now_secs: f64) -> Option<f64> {
        self.newest_secs.map(|t| now_secs - t)
    }

    /// Playback starts again from `epoch`.
    fn set_epoch(&mut self, epoch: Instant) {
        self.clock = epoch;
        self.next = 0;
        self.skipped = 0;
        self.newest_secs = None;
    }
}

fn read_index(dir: &Path) -> Result<Vec<Entry>, FramesError> {
    let path = dir.join(FRAMES_INDEX);
    let text = std::fs::read_to_string(&path).map_err(|e| FramesError::Read {
        path: path.clone(),
        message: if e.kind() == std::io::ErrorKind::NotFound {
            format!(
                "no such file: a frame directory needs a `{FRAMES_INDEX}` index (`file,stamp_s` \
                     per frame), as `hvs run --frames DIR` writes"
            )
        } else {
            e.to_string()
        },
    })?;
    parse_index(dir, &path, &text)
}

fn parse_index(dir: &Path, path: &Path, text: &str) -> Result<Vec<Entry>, FramesError> {
    let index_error = |line: usize, message: String| FramesError::Index {
        path: path.to_owned(),
        line,
        message,
    };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    match lines.next() {
        Some((_, "file,stamp_s")) => {}
        Some((n, other)) => {
            return Err(index_error(
                n,
                format!(
                    "the header is `{}`, expected `file,stamp_s`",
                    other.chars().take(60).collect::<String>()
                ),
            ));
        }
        None => return Err(index_error(1, "empty: no header `file,stamp_s`".into())),
    }
    let mut entries = Vec::new();
    let mut first = None;
    let mut previous = f64::NEG_INFINITY;
    for (n, line) in lines.filter(|(_, l)| !l.is_empty()) {
        let Some((file, stamp)) = line.split_once(',') else {
            return Err(index_error(n, format!("`{line}` is not `file,stamp_s`")));
        };
        let file = file.trim();
        if file.is_empty() || Path::new(file).components().count() != 1 || file.contains("..") {
            return Err(index_error(
                n,
                format!("`{file}` is not a file name inside {}", dir.display()),
            ));
        }
        let stamp: f64 = stamp
            .trim()
            .parse()
            .ok()
            .filter(|s: &f64| s.is_finite())
            .ok_or_else(|| index_error(n, format!("stamp `{}` is not a number", stamp.trim())))?;
        if stamp < previous {
            return Err(index_error(
                n,
                format!("stamp {stamp} s is before the previous frame's ({previous} s)"),
            ));
        }
        previous = stamp;
        let frame = dir.join(file);
        if !frame.is_file() {
            return Err(index_error(
                n,
                format!("{} does not exist", frame.display()),
            ));
        }
        let first = *first.get_or_insert(stamp);
        entries.push(Entry {
            path: frame,
            offset_s: stamp - first,
        });
    }
    if entries.is_empty() {
        return Err(index_error(2, "no frames listed".into()));
    }
    Ok(entries)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn intrinsics(width: u32, height: u32) -> Intrinsics {
        Intrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            width,
            height,
        }
    }

    /// A directory with frames of grey level 10·j at the given stamps.
    fn recording(name: &str, stamps: &[f64]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("hvs-frames-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut index = String::from("file,stamp_s\n");
        for (j, s) in stamps.iter().enumerate() {
            let file = format!("frame_{j:06}.png");
            image::GrayImage::from_pixel(8, 6, image::Luma([10 * j as u8]))
                .save(dir.join(&file))
                .unwrap();
            index.push_str(&format!("{file},{s}\n"));
        }
        std::fs::write(dir.join(FRAMES_INDEX), index).unwrap();
        dir
    }

    #[test]
    fn frames_come_at_their_recorded_offsets_and_the_newest_due_wins() {
        let dir = recording("offsets", &[12.0, 12.1, 12.2, 12.3]);
        let mut camera = FramesCamera::open(&dir, intrinsics(8, 6), Instant::now()).unwrap();
        assert_eq!(camera.len(), 4);
        assert!((camera.duration_s() - 0.3).abs() < 1e-12);
        let first = camera.frame_at(0.0).unwrap().unwrap();
        assert_eq!((first.sequence, first.stamp_secs), (0, 0.0));
        assert_eq!(first.image.get_pixel(0, 0).0, [0]);
        assert!(
            camera.frame_at(0.05).unwrap().is_none(),
            "nothing new is due"
        );
        // Two fell due: the newer is handed out, the older skipped.
        let third = camera.frame_at(0.25).unwrap().unwrap();
        assert_eq!(third.sequence, 2);
        assert!((third.stamp_secs - 0.2).abs() < 1e-12);
        assert_eq!(third.image.get_pixel(3, 3).0, [20]);
        assert_eq!(camera.skipped(), 1);
        assert_eq!(camera.frame_at(0.31).unwrap().unwrap().sequence, 3);
        assert!(camera.next_frame().unwrap().is_none(), "all were played");
        let ended = camera.frame_at(0.5).unwrap_err();
        assert_eq!(FramesCamera::frame_size(&dir).unwrap(), (8, 6));
        let mut replay = FramesCamera::open(&dir, intrinsics(8, 6), Instant::now()).unwrap();
        let sequences: Vec<u64> = std::iter::from_fn(|| replay.next_frame().unwrap())
            .map(|f| f.sequence)
            .collect();
        assert_eq!(sequences, [0, 1, 2, 3], "an offline replay skips nothing");
        assert!(
            matches!(ended, FramesError::Ended { frames: 4, .. }),
            "{ended}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn bad_recordings_are_refused_with_the_file_and_line() {
        let dir = recording("bad", &[0.0, 0.1]);
        let open = |text: &str| {
            std::fs::write(dir.join(FRAMES_INDEX), text).unwrap();
            FramesCamera::open(&dir, intrinsics(8, 6), Instant::now())
                .unwrap_err()
                .to_string()
        };
        let cases = [
            ("", "empty"),
            ("name,time\n", "expected `file,stamp_s`"),
            ("file,stamp_s\n", "no frames listed"),
            (
                "file,stamp_s\nframe_000000.png\n",
                ":2: `frame_000000.png` is not",
            ),
            ("file,stamp_s\nframe_000000.png,soon\n", ":2: stamp `soon`"),
            ("file,stamp_s\nframe_000000.png,NaN\n", "stamp `NaN`"),
            (
                "file,stamp_s\nframe_000001.png,1\nframe_000000.png,0.5\n",
                ":3: stamp 0.5 s is before",
            ),
            ("file,stamp_s\n../etc/passwd,0\n", "not a file name inside"),
            (
                "file,stamp_s\nframe_000009.png,0\n",
                "frame_000009.png does not exist",
            ),
        ];
        for (text, expected) in cases {
            let message = open(text);
            assert!(message.contains(expected), "{text:?}: {message}");
            assert!(message.contains("frames.csv"), "{message}");
        }
        std::fs::remove_file(dir.join(FRAMES_INDEX)).unwrap();
        let missing = FramesCamera::open(&dir, intrinsics(8, 6), Instant::now()).unwrap_err();
        assert!(
            missing.to_string().contains("needs a `frames.csv` index"),
            "{missing}"
        );

        // A frame of the wrong size, or not an image, is refused when it is due.
        std::fs::write(dir.join(FRAMES_INDEX), "file,stamp_s\nframe_000000.png,0\n").unwrap();
        let mut camera = FramesCamera::open(&dir, intrinsics(16, 6), Instant::now()).unwrap();
        let wrong = camera.frame_at(0.0).unwrap_err().to_string();
        assert!(
            wrong.contains("8x6 pixels, but the camera's intrinsics are for 16x6"),
            "{wrong}"
        );
        std::fs::write(dir.join("frame_000000.png"), b"not a png").unwrap();
        let mut camera = FramesCamera::open(&dir, intrinsics(8, 6), Instant::now()).unwrap();
        let garbage = camera.latest_frame().unwrap_err().to_string();
        assert!(
            garbage.starts_with("recorded frames: ") && garbage.contains("frame_000000.png"),
            "{garbage}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}
