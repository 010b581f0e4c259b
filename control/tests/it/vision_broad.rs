//! The detector and planar pose on the broad synthetic set (control/tests/vision/broad/,
//! make_broad_set.py: 240 images drawn at random, OpenCV warpPerspective), by group, beside a
//! plain OpenCV pipeline's figures on the same images (opencv_baseline.json).
//!
//! The PNGs are noise-free; each image records `noise_std` and `noise_seed`, and the reader adds
//! the noise. The Python recipe draws it with numpy's generator; here it comes from our own
//! seeded generator (SplitMix64 and Box-Muller), so the noise has the same distribution but not
//! the same pixels: figures can differ from a bit-identical reproduction in the last digit.

use std::collections::BTreeMap;

use hvs_control::camera::Intrinsics;
use hvs_control::vision::{
    DetectorConfig, MarkerModel, NotFound, PoseSettings, detect, solve_planar_pose,
};
use image::GrayImage;
use nalgebra::Vector2;
use serde_json::Value;

use crate::{isometry, matrix, num, vector};

const GROUPS: [&str; 8] = [
    "all", "clean", "oblique", "small", "blur", "gradient", "clutter", "close",
];

/// The set's folder: control/tests/vision/broad/, or `HVS_BROAD_SET` (e.g. the set of 600 that
/// make_broad_set.py --count 600 makes, see its README).
fn set_dir() -> String {
    std::env::var("HVS_BROAD_SET")
        .unwrap_or_else(|_| format!("{}/tests/vision/broad", env!("CARGO_MANIFEST_DIR")))
}

fn broad_doc(name: &str) -> Value {
    let path = format!("{}/{name}", set_dir());
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// SplitMix64: a small, seeded, well-mixed 64-bit generator.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }
}

/// The set's sensor noise: independent N(0, std²) per pixel, added, rounded, clipped to 0-255.
pub fn add_noise(img: &mut GrayImage, std: f64, seed: u64) {
    if std <= 0.0 {
        return;
    }
    let mut rng = SplitMix(seed);
    let mut spare: Option<f64> = None;
    for p in img.iter_mut() {
        let n = match spare.take() {
            Some(n) => n,
            None => {
                let (u1, u2) = (rng.uniform(), rng.uniform());
                let r = (-2.0 * u1.ln()).sqrt();
                let a = std::f64::consts::TAU * u2;
                spare = Some(r * a.sin());
                r * a.cos()
            }
        };
        *p = (f64::from(*p) + std * n).round().clamp(0.0, 255.0) as u8;
    }
}

/// Loads image `case` of the broad set with its noise added.
pub fn load_noisy(case: &Value) -> GrayImage {
    let path = format!("{}/{}", set_dir(), case["file"].as_str().unwrap());
    let mut img = image::open(&path)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .to_luma8();
    add_noise(
        &mut img,
        num(&case["noise_std"]),
        case["noise_seed"].as_u64().unwrap(),
    );
    img
}

pub fn broad_case(name: &str) -> Value {
    broad_doc("ground_truth.json")["images"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == name)
        .unwrap_or_else(|| panic!("no image {name} in the broad set"))
        .clone()
}

pub fn truth_points(v: &Value) -> Vec<Vector2<f64>> {
    let m = matrix(v);
    (0..m.nrows())
        .map(|r| Vector2::new(m[(r, 0)], m[(r, 1)]))
        .collect()
}

struct Outcome {
    name: String,
    groups: Vec<String>,
    eligible: bool,
    negative: bool,
    result: Result<Vec<f64>, NotFound>,
    /// Per corner (16): the error's component along the outward direction from the square's
    /// centre (px; positive: the square was found too large), and its norm.
    corner_errors: Vec<(f64, f64)>,
    pose_t_mm: f64,
    pose_rot_deg: f64,
    /// Layout RMS, expected corner sigma, edge offset and blur of the detection (px).
    quality: [f64; 4],
}

fn run_case(case: &Value, marker: &MarkerModel, config: &DetectorConfig) -> Outcome {
    let img = load_noisy(case);
    let mut groups: Vec<String> = case["groups"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g.as_str().unwrap().to_owned())
        .collect();
    groups.push("all".into());
    let negative = !case["found"].as_bool().unwrap();
    let eligible =
        !negative && case["fully_inside"].as_bool().unwrap() && num(&case["min_side_px"]) >= 6.0;
    let truth = truth_points(&case["points"]);
    let truth_corners = truth_points(&case["corners"]);
    let (mut pose_t_mm, mut pose_rot_deg) = (f64::NAN, f64::NAN);
    let mut corner_errors = Vec::new();
    let mut quality = [f64::NAN; 4];
    let result = detect(&img, marker, config).map(|found| {
        let k = vector(&case["intrinsics_fx_fy_cx_cy"]);
        let k = Intrinsics::new(k[0], k[1], k[2], k[3], img.width(), img.height()).unwrap();
        if let Ok(pose) = solve_planar_pose(
            &marker.centres,
            &found.points,
            &k,
            None,
            &PoseSettings::default(),
        ) {
            let gt = isometry(&case["camera_from_marker"]);
            let p = pose.camera_from_marker;
            pose_t_mm = (p.translation.vector - gt.translation.vector).norm() * 1e3;
            pose_rot_deg = p.rotation.angle_to(&gt.rotation).to_degrees();
        }
        quality = [
            found.layout_rms_px,
            found.corner_sigma_px,
            found.edge_offset_px,
            found.blur_px,
        ];
        for (s, square) in found.corners.iter().enumerate() {
            for (k, c) in square.iter().enumerate() {
                let t = truth_corners[4 * s + k];
                let out = (t - truth[s]).normalize();
                corner_errors.push(((c - t).dot(&out), (c - t).norm()));
            }
        }
        found
            .points
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).norm())
            .collect()
    });
    Outcome {
        name: case["name"].as_str().unwrap().to_owned(),
        groups,
        eligible,
        negative,
        result,
        corner_errors,
        pose_t_mm,
        pose_rot_deg,
        quality,
    }
}

/// The `q` quantile (linear interpolation between order statistics, as numpy's default).
fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let pos = q * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

#[derive(Default)]
struct GroupStats {
    eligible: usize,
    found_eligible: usize,
    centre_errors: Vec<f64>,
    corner_errors: Vec<f64>,
    pose_t_mm: Vec<f64>,
    pose_rot_deg: Vec<f64>,
}

/// Writes each image's outcome as one JSON line (for looking into the figures).
fn dump(path: &str, outcomes: &[Outcome]) {
    let lines: Vec<String> = outcomes
        .iter()
        .map(|o| {
            serde_json::json!({
                "name": o.name,
                "groups": o.groups,
                "eligible": o.eligible,
                "negative": o.negative,
                "found": o.result.is_ok(),
                "reason": o.result.as_ref().err().map(ToString::to_string),
                "centre_errors": o.result.as_ref().ok(),
                "corner_radial": o.corner_errors.iter().map(|c| c.0).collect::<Vec<_>>(),
                "corner_errors": o.corner_errors.iter().map(|c| c.1).collect::<Vec<_>>(),
                "pose_t_mm": o.pose_t_mm,
                "pose_rot_deg": o.pose_rot_deg,
                "quality": o.quality,
            })
            .to_string()
        })
        .collect();
    std::fs::write(path, lines.join("\n")).unwrap_or_else(|e| panic!("{path}: {e}"));
}

/// Found rate, centre and pose errors by group against OpenCV's, and the negatives; asserts the
/// detector's goals: found >= 99 % of the eligible positives, every negative rejected, centre
/// error median <= 0.05 px on the clean group and p95 <= 0.3 px over all found positives.
#[test]
fn broad_set_by_group_against_opencv() {
    let doc = broad_doc("ground_truth.json");
    let baseline = broad_doc("opencv_baseline.json");
    let cases = doc["images"].as_array().unwrap();
    let marker = MarkerModel::default();
    let config = DetectorConfig::default();
    // Two threads: the machine this runs on has two cores.
    let outcomes: Vec<Outcome> = std::thread::scope(|s| {
        let (a, b) = cases.split_at(cases.len() / 2);
        let handles: Vec<_> = [a, b]
            .into_iter()
            .map(|part| {
                let marker = &marker;
                let config = &config;
                s.spawn(move || {
                    part.iter()
                        .map(|c| run_case(c, marker, config))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });

    if let Ok(path) = std::env::var("HVS_BROAD_DUMP") {
        dump(&path, &outcomes);
    }
    let mut stats: BTreeMap<&str, GroupStats> = BTreeMap::new();
    let mut missed = Vec::new();
    let mut false_detections = Vec::new();
    let mut negatives = 0;
    for o in &outcomes {
        if o.negative {
            negatives += 1;
            if o.result.is_ok() {
                false_detections.push(o.name.clone());
            }
            continue;
        }
        if o.eligible && o.result.is_err() {
            missed.push(format!(
                "{} ({}): {}",
                o.name,
                o.groups.join(","),
                o.result
                    .as_ref()
                    .err()
                    .map_or(String::new(), |e| e.to_string())
            ));
        }
        for g in &o.groups {
            let Some(&g) = GROUPS.iter().find(|x| **x == g.as_str()) else {
                continue;
            };
            let st = stats.entry(g).or_default();
            if o.eligible {
                st.eligible += 1;
                st.found_eligible += usize::from(o.result.is_ok());
            }
            if let Ok(errs) = &o.result {
                st.centre_errors.extend(errs);
                st.corner_errors.extend(o.corner_errors.iter().map(|c| c.1));
                st.pose_t_mm.push(o.pose_t_mm);
                st.pose_rot_deg.push(o.pose_rot_deg);
            }
        }
    }

    eprintln!(
        "broad set, {} images: hvs detector | OpenCV 5.1 baseline (opencv_baseline.json); \
         ctr: centre error, cor: corner error (px), t: translation error (mm), rot: (deg)",
        outcomes.len()
    );
    let columns = [
        "found rate",
        "ctr med",
        "ctr p95",
        "ctr max",
        "cor med",
        "cor p95",
        "t med",
        "t p95",
        "rot med",
        "rot p95",
    ];
    let mut header = format!("{:9} {:>4}", "group", "elig");
    for c in columns {
        header += &format!(" {c:>13}");
    }
    eprintln!("{header}");
    for g in GROUPS {
        let st = stats
            .get(g)
            .unwrap_or_else(|| panic!("no image in group {g}"));
        let cv_corners = &baseline["refinement"][format!("subpix/{g}")];
        let cv = |v: &Value| v.as_f64().map_or("-".to_owned(), |x| format!("{x:.3}"));
        let q = |v: &[f64], p: f64| quantile(v, p);
        let rate = st.found_eligible as f64 / st.eligible.max(1) as f64;
        let ours = [
            rate,
            q(&st.centre_errors, 0.5),
            q(&st.centre_errors, 0.95),
            q(&st.centre_errors, 1.0),
            q(&st.corner_errors, 0.5),
            q(&st.corner_errors, 0.95),
            q(&st.pose_t_mm, 0.5),
            q(&st.pose_t_mm, 0.95),
            q(&st.pose_rot_deg, 0.5),
            q(&st.pose_rot_deg, 0.95),
        ];
        let theirs = [
            cv(&baseline["summary"][g]["found_rate_eligible"]),
            cv(&baseline["summary"][g]["centre_err_px_median"]),
            cv(&baseline["summary"][g]["centre_err_px_p95"]),
            cv(&baseline["summary"][g]["centre_err_px_max"]),
            cv(&cv_corners["corner_err_px_median"]),
            cv(&cv_corners["corner_err_px_p95"]),
            cv(&baseline["summary"][g]["pose_t_mm_median"]),
            cv(&baseline["summary"][g]["pose_t_mm_p95"]),
            cv(&baseline["summary"][g]["pose_rot_deg_median"]),
            cv(&baseline["summary"][g]["pose_rot_deg_p95"]),
        ];
        let mut row = format!("{g:9} {:>4}", st.eligible);
        for (a, b) in ours.iter().zip(&theirs) {
            row += &format!(" {a:>6.3}|{b:<6}");
        }
        eprintln!("{row}");
    }
    let rejected = negatives - false_detections.len();
    let cv_negatives = baseline["negatives"].as_object().unwrap();
    let cv_count = |key: &str| {
        cv_negatives
            .values()
            .map(|k| k[key].as_u64().unwrap())
            .sum::<u64>()
    };
    eprintln!(
        "negatives rejected: {rejected}/{negatives} (OpenCV {}/{})",
        cv_count("rejected"),
        cv_count("images")
    );
    for m in &missed {
        eprintln!("missed: {m}");
    }
    for o in &outcomes {
        if let Ok(errs) = &o.result {
            let worst = errs.iter().fold(0.0f64, |a, &b| a.max(b));
            if worst > 0.3 {
                eprintln!(
                    "large centre error: {} ({}): {worst:.3} px",
                    o.name,
                    o.groups.join(",")
                );
            }
        }
    }

    assert!(
        false_detections.is_empty(),
        "negatives reported as markers: {false_detections:?}"
    );
    for g in GROUPS {
        let st = &stats[g];
        let rate = st.found_eligible as f64 / st.eligible.max(1) as f64;
        assert!(
            rate >= 0.99,
            "group {g}: found {}/{} ({rate:.3}) of the eligible positives; missed: {missed:#?}",
            st.found_eligible,
            st.eligible
        );
    }
    let clean_median = quantile(&stats["clean"].centre_errors, 0.5);
    assert!(
        clean_median <= 0.05,
        "clean centre error median {clean_median:.4} px"
    );
    let p95 = quantile(&stats["all"].centre_errors, 0.95);
    assert!(p95 <= 0.3, "centre error p95 {p95:.4} px over all found");
}
