//! The servo laws mapped to the whole robot: IBVS (Eq. 31), PBVS (Eq. 27), the hybrid law
//! (Eqs. 32-33), and the joint-space command of Eqs. (17) and (34).

use nalgebra::{Isometry3, Vector6};

use crate::camera::Intrinsics;
use crate::ibvs::{Ibvs, ImageError, ImagePoints};
use crate::kinematics::{Command, GlobalJacobianMatrix};
use crate::pbvs::{Pbvs, pose_error};
use crate::pinv::{PseudoInverseMethod, pseudo_inverse};
use crate::velocity_twist::world_gripper_twist_from_camera_twist;

/// The three laws the paper compares, by name: what `--method`, robot.toml's `[servo] method`
/// and the records call the law. [`Law::with_gains`] makes the [`ServoLaw`] it names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Law {
    /// Image-based (Eq. 31).
    Ibvs,
    /// Position-based (Eq. 27).
    Pbvs,
    /// The hybrid law (Eq. 33).
    Hvs,
}

impl Law {
    /// All three, in the paper's Table 1 order.
    pub const ALL: [Self; 3] = [Self::Ibvs, Self::Pbvs, Self::Hvs];
    /// Their names, in the same order.
    pub const NAMES: [&'static str; 3] = ["ibvs", "pbvs", "hvs"];

    /// The lower-case name (`ibvs`, `pbvs`, `hvs`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Ibvs => "ibvs",
            Self::Pbvs => "pbvs",
            Self::Hvs => "hvs",
        }
    }

    /// The law with constant gains: IBVS λ = `ibvs`, PBVS κ = `pbvs`, the hybrid law κ, λ =
    /// `hybrid` (the paper's: 0.2, 0.2 and [0.1, 0.1]).
    pub fn with_gains(self, ibvs: f64, pbvs: f64, hybrid: [f64; 2]) -> ServoLaw {
        let image = |g| Ibvs {
            gain: crate::gain::Gain::Constant(g),
            ..Ibvs::default()
        };
        let position = |g| Pbvs {
            gain: crate::gain::Gain::Constant(g),
            ..Pbvs::default()
        };
        match self {
            Self::Ibvs => ServoLaw::Ibvs(image(ibvs)),
            Self::Pbvs => ServoLaw::Pbvs(position(pbvs)),
            Self::Hvs => ServoLaw::Hybrid {
                pbvs: position(hybrid[0]),
                ibvs: image(hybrid[1]),
            },
        }
    }
}

impl std::fmt::Display for Law {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Law {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| format!("`{s}`: expected hvs, ibvs or pbvs"))
    }
}

/// A law with its gains: what drives the gripper (or, in [`crate::free_camera`], a free
/// camera).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ServoLaw {
    /// Eq. (31): `V_g = −λ H L_i⁺ e_i`.
    Ibvs(Ibvs),
    /// Eq. (27): `V_g = −κ L_p⁻¹ e_p`.
    Pbvs(Pbvs),
    /// Eq. (33): `V_g = −κ L_p⁻¹ e_p − λ H L_i⁺ e_i`.
    Hybrid {
        /// The position part, gain κ.
        pbvs: Pbvs,
        /// The image part, gain λ.
        ibvs: Ibvs,
    },
}

impl ServoLaw {
    /// The paper's IBVS, λ = 0.2.
    pub fn paper_ibvs() -> Self {
        Self::Ibvs(Ibvs::default())
    }

    /// The paper's PBVS, κ = 0.2.
    pub fn paper_pbvs() -> Self {
        Self::Pbvs(Pbvs::default())
    }

    /// The paper's HVS, κ = λ = 0.1.
    pub fn paper_hybrid() -> Self {
        Self::Hybrid {
            pbvs: Pbvs {
                gain: crate::gain::Gain::Constant(0.1),
                ..Pbvs::default()
            },
            ibvs: Ibvs {
                gain: crate::gain::Gain::Constant(0.1),
                ..Ibvs::default()
            },
        }
    }
}

/// What a law needs at one control period, all estimated (never ground truth).
#[derive(Debug, Clone, Copy)]
pub struct ServoInputs<'a> {
    /// Estimated gripper pose in the world (after the Kalman filter).
    pub world_from_gripper: &'a Isometry3<f64>,
    /// The grasp pose of the gripper in the world.
    pub world_from_goal: &'a Isometry3<f64>,
    /// Camera pose in the world (for H).
    pub world_from_camera: &'a Isometry3<f64>,
    /// The hand-eye transform (the paper's T_c2e).
    pub camera_from_gripper: &'a Isometry3<f64>,
    /// Detected feature points with their depths.
    pub current: &'a ImagePoints,
    /// Feature points and depths at the goal.
    pub desired: &'a ImagePoints,
    /// Camera intrinsics.
    pub intrinsics: &'a Intrinsics,
}

/// What a law produced.
#[derive(Debug, Clone, PartialEq)]
pub struct LawOutput {
    /// The gripper twist V_g in the world (v, ω).
    pub gripper_twist: Vector6<f64>,
    /// e_p = (t − t0, θu).
    pub pose_error: Vector6<f64>,
    /// e_i in the IBVS feature space (pixels by default).
    pub image_error: ImageError,
    /// Smallest singular value of L_i (NaN for PBVS).
    pub interaction_smallest_singular_value: f64,
}

impl LawOutput {
    /// The Lyapunov function of Eq. (36): `V = ½ (e_pᵀ e_p + e_iᵀ e_i)`.
    ///
    /// It adds metres, radians and pixels, as printed; it is a convergence monitor, not a metric.
    pub fn lyapunov(&self) -> f64 {
        0.5 * (self.pose_error.norm_squared() + self.image_error.norm_squared())
    }

    /// The gripper position error |e_t| (m).
    pub fn position_error(&self) -> f64 {
        self.pose_error.fixed_rows::<3>(0).norm()
    }

    /// The gripper rotation error θ = |θu| (rad).
    pub fn rotation_error(&self) -> f64 {
        self.pose_error.fixed_rows::<3>(3).norm()
    }

    /// The RMS image error of the four points (px).
    pub fn pixel_rms(&self) -> f64 {
        (self.image_error.norm_squared() / 4.0).sqrt()
    }
}

impl ServoLaw {
    /// The gripper twist this law commands (Eqs. 27, 31, 33).
    pub fn gripper_twist(&self, inputs: &ServoInputs<'_>) -> LawOutput {
        let pbvs_rotation = match self {
            Self::Pbvs(p) | Self::Hybrid { pbvs: p, .. } => p.rotation,
            Self::Ibvs(_) => Default::default(),
        };
        let e_p = pose_error(
            inputs.world_from_gripper,
            inputs.world_from_goal,
            pbvs_rotation,
        );
        let image_part = |ibvs: &Ibvs| {
            let out = ibvs.camera_twist(inputs.current, inputs.desired, inputs.intrinsics);
            let h = world_gripper_twist_from_camera_twist(
                inputs.world_from_camera,
                inputs.camera_from_gripper,
            );
            (h * out.camera_twist, out)
        };
        let (twist, image_error, sigma) = match self {
            Self::Ibvs(ibvs) => {
                let (v, out) = image_part(ibvs);
                (v, out.error, out.smallest_singular_value)
            }
            Self::Pbvs(pbvs) => {
                let (v, _) = pbvs.gripper_twist(&e_p);
                let e_i =
                    Ibvs::default().image_error(inputs.current, inputs.desired, inputs.intrinsics);
                (v, e_i, f64::NAN)
            }
            Self::Hybrid { pbvs, ibvs } => {
                let (vp, _) = pbvs.gripper_twist(&e_p);
                let (vi, out) = image_part(ibvs);
                (vp + vi, out.error, out.smallest_singular_value)
            }
        };
        LawOutput {
            gripper_twist: twist,
            pose_error: e_p,
            image_error,
            interaction_smallest_singular_value: sigma,
        }
    }
}

/// Eqs. (17)/(34): the whole-body command `(θ̇1..θ̇6, ω, v) = J⁺ V_g`, with the pseudo-inverse's
/// smallest singular value (how close the whole robot is to a singularity).
pub fn joint_command(
    global_jacobian: &GlobalJacobianMatrix,
    gripper_twist: &Vector6<f64>,
    method: PseudoInverseMethod,
) -> (Command, f64) {
    let pinv = pseudo_inverse(global_jacobian, method);
    (pinv.matrix * gripper_twist, pinv.smallest_singular_value())
}
