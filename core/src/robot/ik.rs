//! Damped-least-squares inverse kinematics that honours joint limits and says why a target
//! cannot be reached.

use super::Robot;
use crate::types::{JointTarget, DOF};
use k::nalgebra::{Isometry3, Matrix6, Vector6};
use rand::{Rng, SeedableRng};

/// IK tuning. Defaults suit the tabletop arm (1 mm, 0.5°).
#[derive(Debug, Clone, Copy)]
pub struct IkOptions {
    /// Converged when the position error is below this (metres).
    pub position_tolerance: f64,
    /// Converged when the orientation error is below this (radians).
    pub angle_tolerance: f64,
    /// Iterations per attempt.
    pub max_iterations: usize,
    /// Extra attempts from random seeds after the first (from the given seed).
    pub restarts: usize,
    /// Base damping λ.
    pub damping: f64,
    /// Length (m) that weighs one radian of orientation error against position error.
    pub orientation_scale: f64,
    /// Seed for the restart configurations.
    pub rng_seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            position_tolerance: 1e-3,
            angle_tolerance: 0.5f64.to_radians(),
            max_iterations: 150,
            restarts: 12,
            damping: 0.02,
            orientation_scale: 0.15,
            rng_seed: 0,
        }
    }
}

/// A converged IK solution.
#[derive(Debug, Clone, Copy)]
pub struct IkSolution {
    pub joints: JointTarget,
    /// Remaining position error, metres.
    pub position_error: f64,
    /// Remaining orientation error, radians.
    pub angle_error: f64,
    /// Iterations used in the successful attempt.
    pub iterations: usize,
    /// Which attempt succeeded (0 = from the given seed).
    pub attempt: usize,
}

/// Why IK failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum IkError {
    #[error(
        "target unreachable: it is {distance:.3} m from the shoulder, beyond the arm's reach of {reach:.3} m"
    )]
    OutOfReach { distance: f64, reach: f64 },
    #[error(
        "target unreachable within joint limits: best attempt is {position_error_mm:.1} mm and \
         {angle_error_deg:.1}° away after {attempts} attempts"
    )]
    NotConverged {
        position_error_mm: f64,
        angle_error_deg: f64,
        attempts: usize,
        best: JointTarget,
    },
    #[error("target pose is not finite")]
    NonFinite,
}

/// Pose error (position xyz, rotation-vector xyz) taking `current` to `target`, world frame.
pub fn pose_error(current: &Isometry3<f64>, target: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

impl Robot {
    /// Solve for joints that put the TCP at `target` (world frame), starting from `seed`.
    ///
    /// ```
    /// use rgmp::robot::{IkOptions, Robot};
    /// let robot = Robot::default_arm().unwrap();
    /// let q = rgmp::JointTarget([0.3, 0.5, 1.0, 0.2, 0.8, -0.4]);
    /// let target = robot.tcp(&q);
    /// let sol = robot.ik(&target, &robot.home(), &IkOptions::default()).unwrap();
    /// assert!(sol.position_error < 1e-3);
    /// ```
    pub fn ik(
        &self,
        target: &Isometry3<f64>,
        seed: &JointTarget,
        opts: &IkOptions,
    ) -> Result<IkSolution, IkError> {
        let t = target.translation.vector;
        if !t.iter().all(|v| v.is_finite()) || !target.rotation.coords.iter().all(|v| v.is_finite())
        {
            return Err(IkError::NonFinite);
        }
        let distance = (t - self.shoulder).norm();
        if distance > self.max_reach + opts.position_tolerance {
            return Err(IkError::OutOfReach {
                distance,
                reach: self.max_reach,
            });
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.rng_seed);
        let mut best: Option<(f64, f64, JointTarget)> = None;
        for attempt in 0..=opts.restarts {
            let start = if attempt == 0 {
                self.clamp(seed)
            } else {
                let mut q = JointTarget::default();
                for i in 0..DOF {
                    let l = self.limits[i];
                    q.0[i] = rng.gen_range(l.lower..l.upper);
                }
                q
            };
            match self.dls(target, start, opts) {
                Ok((q, pe, ae, it)) => {
                    return Ok(IkSolution {
                        joints: q,
                        position_error: pe,
                        angle_error: ae,
                        iterations: it,
                        attempt,
                    })
                }
                Err((q, pe, ae)) => {
                    let score = pe + ae * opts.orientation_scale;
                    if best.is_none_or(|(bp, ba, _)| score < bp + ba * opts.orientation_scale) {
                        best = Some((pe, ae, q));
                    }
                }
            }
        }
        let (pe, ae, q) = best.expect("at least one attempt");
        Err(IkError::NotConverged {
            position_error_mm: pe * 1e3,
            angle_error_deg: ae.to_degrees(),
            attempts: opts.restarts + 1,
            best: q,
        })
    }

    /// One DLS descent. Ok((q, pos_err, ang_err, iterations)) or Err((best q, errors)).
    #[allow(clippy::type_complexity)]
    fn dls(
        &self,
        target: &Isometry3<f64>,
        mut q: JointTarget,
        opts: &IkOptions,
    ) -> Result<(JointTarget, f64, f64, usize), (JointTarget, f64, f64)> {
        let w = opts.orientation_scale;
        let weigh = |e: &Vector6<f64>| Vector6::new(e[0], e[1], e[2], e[3] * w, e[4] * w, e[5] * w);
        let (mut tcp, mut jac) = self.tcp_and_jacobian(&q);
        let mut e = pose_error(&tcp, target);
        let mut cost = weigh(&e).norm();
        let mut lambda = opts.damping;
        for it in 0..opts.max_iterations {
            let pe = e.fixed_rows::<3>(0).norm();
            let ae = e.fixed_rows::<3>(3).norm();
            if pe < opts.position_tolerance && ae < opts.angle_tolerance {
                return Ok((q, pe, ae, it));
            }
            let mut jw = jac;
            for c in 0..DOF {
                for r in 3..6 {
                    jw[(r, c)] *= w;
                }
            }
            let ew = weigh(&e);
            let jjt = jw * jw.transpose() + Matrix6::identity() * (lambda * lambda);
            let Some(step) = jjt.cholesky().map(|ch| jw.transpose() * ch.solve(&ew)) else {
                lambda *= 4.0;
                continue;
            };
            let max_step = step.amax();
            let step = if max_step > 0.4 {
                step * (0.4 / max_step)
            } else {
                step
            };
            let mut cand = q;
            for i in 0..DOF {
                cand.0[i] += step[i];
            }
            let cand = self.clamp(&cand);
            let (ctcp, cjac) = self.tcp_and_jacobian(&cand);
            let ce = pose_error(&ctcp, target);
            let ccost = weigh(&ce).norm();
            if ccost < cost {
                q = cand;
                tcp = ctcp;
                jac = cjac;
                e = ce;
                cost = ccost;
                lambda = (lambda * 0.5).max(1e-4);
            } else {
                lambda *= 3.0;
                if lambda > 10.0 {
                    break; // stuck at a limit or a local minimum
                }
            }
        }
        let _ = tcp;
        let pe = e.fixed_rows::<3>(0).norm();
        let ae = e.fixed_rows::<3>(3).norm();
        if pe < opts.position_tolerance && ae < opts.angle_tolerance {
            Ok((q, pe, ae, opts.max_iterations))
        } else {
            Err((q, pe, ae))
        }
    }
}
