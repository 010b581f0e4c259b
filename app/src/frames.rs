//! Writers that never lose a user's files: frame sequences and single outputs.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use image::RgbImage;

/// Refuses to replace an existing file unless `force`.
pub fn check_new_file(path: &Path, force: bool) -> anyhow::Result<()> {
    if path.exists() && !force {
        bail!("{} exists; pass --force to overwrite it", path.display());
    }
    Ok(())
}

/// Writes `DIR/frame_000123.png`, numbered by control iteration. An existing non-empty `DIR` is
/// refused unless `force` (then its old `frame_*.png` files are removed first, nothing else).
#[derive(Debug)]
pub struct FrameWriter {
    dir: PathBuf,
    written: usize,
}

impl FrameWriter {
    /// Prepares `dir` (created if missing).
    pub fn create(dir: &Path, force: bool) -> anyhow::Result<Self> {
        if dir.exists() {
            if !dir.is_dir() {
                bail!("{} is not a directory", dir.display());
            }
            let mut entries =
                std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))?;
            if entries.next().is_some() {
                if !force {
                    bail!(
                        "{} is not empty; pass --force to write frames into it",
                        dir.display()
                    );
                }
                for entry in std::fs::read_dir(dir)? {
                    let path = entry?.path();
                    let is_frame = path
                        .file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("frame_") && n.ends_with(".png"));
                    if is_frame {
                        std::fs::remove_file(&path)
                            .with_context(|| format!("cannot remove {}", path.display()))?;
                    }
                }
            }
        } else {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        Ok(Self {
            dir: dir.to_owned(),
            written: 0,
        })
    }

    /// Writes the frame of control iteration `iteration`.
    pub fn write(&mut self, iteration: usize, frame: &RgbImage) -> anyhow::Result<PathBuf> {
        let path = self.dir.join(format!("frame_{iteration:06}.png"));
        frame
            .save(&path)
            .with_context(|| format!("cannot write {}", path.display()))?;
        self.written += 1;
        Ok(path)
    }

    /// Frames written so far.
    pub fn written(&self) -> usize {
        self.written
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("hvs-frames-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn frames_never_overwrite_a_users_directory_without_force() {
        let dir = temp("a");
        let mut w = FrameWriter::create(&dir, false).expect("new dir");
        let img = RgbImage::new(3, 2);
        assert!(
            w.write(7, &img)
                .expect("write")
                .ends_with("frame_000007.png")
        );
        // Now non-empty: refused without --force, and the user's other files survive --force.
        let e = FrameWriter::create(&dir, false)
            .expect_err("non-empty")
            .to_string();
        assert!(e.contains("not empty") && e.contains("--force"), "{e}");
        std::fs::write(dir.join("notes.txt"), "mine").expect("write");
        FrameWriter::create(&dir, true).expect("forced");
        assert!(!dir.join("frame_000007.png").exists());
        assert!(dir.join("notes.txt").exists());
        let file = dir.join("notes.txt");
        assert!(FrameWriter::create(&file, true).is_err());
        assert!(check_new_file(&file, false).is_err());
        assert!(check_new_file(&file, true).is_ok());
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
