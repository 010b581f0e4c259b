//! The marker: a flat board with four identical dark squares, and its TOML description.

use nalgebra::Vector2;
use serde::Deserialize;

use crate::error::{Error, Result};

/// A planar marker: four dark squares of side `square_side` on a light board.
///
/// Marker frame: origin at the board centre, x to the viewer's right, y up, z out of the board
/// towards the viewer. The squares are identical, so the detector orders them assuming the
/// camera is roughly upright: a roll of the image within about ±45° of the board's.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerModel {
    /// Board width and height (m).
    pub board_size: [f64; 2],
    /// Side of each square (m).
    pub square_side: f64,
    /// Square centres in the marker frame (m): top-left, top-right, bottom-right, bottom-left
    /// as seen facing the board.
    pub centres: [Vector2<f64>; 4],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MarkerFile {
    board_size: [f64; 2],
    square_side: f64,
    centres: [[f64; 2]; 4],
}

impl Default for MarkerModel {
    /// The paper's board: 0.40 m x 0.40 m, squares of 0.06 m at (±0.10, ±0.10) m.
    fn default() -> Self {
        Self::from_toml(hvs_assets::MARKER_TOML, hvs_assets::MARKER_TOML_NAME)
            .expect("the embedded marker is valid (checked by tests)")
    }
}

impl MarkerModel {
    /// Reads a marker description (keys `board_size`, `square_side`, `centres`); errors name
    /// `source_name` and, for syntax and type errors, the line and key.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self> {
        let file: MarkerFile = toml::from_str(text).map_err(|e| Error::MarkerFile {
            source_name: source_name.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        let model = Self {
            board_size: file.board_size,
            square_side: file.square_side,
            centres: file.centres.map(|[x, y]| Vector2::new(x, y)),
        };
        model.validate().map_err(|message| Error::MarkerFile {
            source_name: source_name.to_owned(),
            message,
        })?;
        Ok(model)
    }

    fn validate(&self) -> std::result::Result<(), String> {
        let finite = self
            .board_size
            .iter()
            .chain([&self.square_side])
            .all(|x| x.is_finite())
            && self
                .centres
                .iter()
                .all(|c| c.x.is_finite() && c.y.is_finite());
        if !finite {
            return Err("all values must be finite numbers".into());
        }
        if self.board_size.iter().any(|&s| s <= 0.0) {
            return Err(format!(
                "board_size must be positive, got {:?}",
                self.board_size
            ));
        }
        if self.square_side <= 0.0 {
            return Err(format!(
                "square_side must be positive, got {}",
                self.square_side
            ));
        }
        let h = self.square_side / 2.0;
        for (i, c) in self.centres.iter().enumerate() {
            if c.x.abs() + h > self.board_size[0] / 2.0 || c.y.abs() + h > self.board_size[1] / 2.0
            {
                return Err(format!(
                    "square {} at ({}, {}) does not fit on the board",
                    i + 1,
                    c.x,
                    c.y
                ));
            }
        }
        for i in 0..4 {
            for j in i + 1..4 {
                let d = self.centres[i] - self.centres[j];
                if d.x.abs() < 1.5 * self.square_side && d.y.abs() < 1.5 * self.square_side {
                    return Err(format!(
                        "squares {} and {} overlap or nearly touch",
                        i + 1,
                        j + 1
                    ));
                }
            }
        }
        // The documented order: each centre in its own quadrant around the mean, TL, TR, BR, BL.
        let mean = self.centres.iter().sum::<Vector2<f64>>() / 4.0;
        let quadrant = [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)];
        for (i, (c, (sx, sy))) in self.centres.iter().zip(quadrant).enumerate() {
            let d = c - mean;
            if d.x * sx <= 0.0 || d.y * sy <= 0.0 {
                return Err(format!(
                    "centres must be ordered top-left, top-right, bottom-right, bottom-left (marker y up); centre {} is not",
                    i + 1
                ));
            }
        }
        Ok(())
    }

    /// The four corners of square `i` in the marker frame: top-left, top-right, bottom-right,
    /// bottom-left as seen facing the board.
    pub fn square_corners(&self, i: usize) -> [Vector2<f64>; 4] {
        let c = self.centres[i];
        let h = self.square_side / 2.0;
        [
            Vector2::new(c.x - h, c.y + h),
            Vector2::new(c.x + h, c.y + h),
            Vector2::new(c.x + h, c.y - h),
            Vector2::new(c.x - h, c.y - h),
        ]
    }

    /// Smallest distance between two square centres over the square side: a layout invariant
    /// the detector uses to reject clutter.
    pub fn spacing_ratio(&self) -> f64 {
        let mut d = f64::INFINITY;
        for i in 0..4 {
            for j in i + 1..4 {
                d = d.min((self.centres[i] - self.centres[j]).norm());
            }
        }
        d / self.square_side
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_marker_is_the_papers() {
        let m = MarkerModel::default();
        assert_eq!(m.board_size, [0.4, 0.4]);
        assert_eq!(m.square_side, 0.06);
        assert_eq!(m.centres[0], Vector2::new(-0.1, 0.1));
        assert_eq!(m.square_corners(2)[2], Vector2::new(0.13, -0.13));
    }

    #[test]
    fn bad_files_name_file_line_and_key() {
        let text = "board_size = [0.4, 0.4]\nsquare_side = \"big\"\ncentres = [[-0.1, 0.1], [0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]]\n";
        let e = MarkerModel::from_toml(text, "my.toml")
            .expect_err("invalid")
            .to_string();
        assert!(
            e.contains("my.toml") && e.contains("line 2") && e.contains("square_side"),
            "{e}"
        );
        let text = "board_size = [0.4, 0.4]\nsquare_side = 0.06\nsquare_colour = 1\ncentres = [[-0.1, 0.1], [0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]]\n";
        let e = MarkerModel::from_toml(text, "my.toml")
            .expect_err("invalid")
            .to_string();
        assert!(e.contains("square_colour") && e.contains("line 3"), "{e}");
        let text = "board_size = [0.4, 0.4]\nsquare_side = -0.06\ncentres = [[-0.1, 0.1], [0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]]\n";
        let e = MarkerModel::from_toml(text, "my.toml")
            .expect_err("invalid")
            .to_string();
        assert!(e.contains("square_side must be positive"), "{e}");
        let text = "board_size = [0.4, 0.4]\nsquare_side = 0.06\ncentres = [[0.1, 0.1], [-0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]]\n";
        let e = MarkerModel::from_toml(text, "my.toml")
            .expect_err("invalid")
            .to_string();
        assert!(e.contains("ordered"), "{e}");
    }
}
