//! hvs-control's integration tests: reference data from independent tools (Pinocchio,
//! roboticstoolbox-python, ViSP 3.5, numpy/scipy/filterpy) and finite differences.
#![allow(missing_docs, clippy::unwrap_used)]

mod finite_differences;
mod free_camera;
mod reference_distortion;
mod reference_hand_eye;
mod reference_kinematics;
mod reference_numeric;
mod reference_ur_models;
mod reference_visp;
mod servo_loop;
mod vision;
mod vision_broad;
mod vision_regressions;
mod vision_tracker;

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion,
};
use serde_json::Value;

/// Reads `control/tests/reference/<name>`.
pub fn load(name: &str) -> Value {
    let path = format!("{}/tests/reference/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

pub fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

pub fn vector(v: &Value) -> DVector<f64> {
    DVector::from_iterator(
        v.as_array().unwrap().len(),
        v.as_array().unwrap().iter().map(num),
    )
}

/// A matrix given as a list of rows.
pub fn matrix(v: &Value) -> DMatrix<f64> {
    let rows = v.as_array().unwrap();
    let ncols = rows[0].as_array().unwrap().len();
    DMatrix::from_fn(rows.len(), ncols, |r, c| num(&rows[r][c]))
}

pub fn rotation(v: &Value) -> Rotation3<f64> {
    let m = matrix(v);
    Rotation3::from_matrix_unchecked(Matrix3::from_fn(|r, c| m[(r, c)]))
}

pub fn isometry(v: &Value) -> Isometry3<f64> {
    let m = matrix(v);
    let m4 = Matrix4::from_fn(|r, c| m[(r, c)]);
    let r = Rotation3::from_matrix_unchecked(m4.fixed_view::<3, 3>(0, 0).into_owned());
    Isometry3::from_parts(
        Translation3::new(m4[(0, 3)], m4[(1, 3)], m4[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// Largest absolute entry-wise difference between two matrices of the same shape.
pub fn max_diff<A, B>(a: A, b: B) -> f64
where
    A: IntoIterator<Item = f64>,
    B: IntoIterator<Item = f64>,
{
    let (a, b): (Vec<f64>, Vec<f64>) = (a.into_iter().collect(), b.into_iter().collect());
    assert_eq!(a.len(), b.len(), "shapes differ");
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Row-major entries of a JSON matrix, for comparison with a nalgebra matrix's row-major order.
pub fn rows_of<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::RawStorage<f64, R, C>>(
    m: &nalgebra::Matrix<f64, R, C, S>,
) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|r| (0..m.ncols()).map(move |c| m[(r, c)]))
        .collect()
}

pub fn json_rows(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .flat_map(|row| row.as_array().unwrap().iter().map(num).collect::<Vec<_>>())
        .collect()
}
