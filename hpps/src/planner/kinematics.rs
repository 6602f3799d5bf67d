//! Unicycle kinematics and the admissible control window shared by the tree,
//! the tracker and the simulator, so every part enforces the same limits.
use crate::error::{Error, Result};
use crate::pose::{wrap_angle, Pose2};
use serde::{Deserialize, Serialize};

/// Velocity and acceleration limits of the robot, plus its footprint.
///
/// Defaults are for the HPPS collection robot (0.45 m × 0.416 m body, paper
/// §Experiment Platform); the speed limits are project choices for an indoor
/// airport hall.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotLimits {
    /// Slowest linear velocity, m/s (negative allows slow reversing).
    pub v_min: f64,
    /// Fastest linear velocity, m/s.
    pub v_max: f64,
    /// Largest |linear acceleration|, m/s².
    pub a_max: f64,
    /// Largest |angular velocity|, rad/s.
    pub w_max: f64,
    /// Largest |angular acceleration|, rad/s².
    pub alpha_max: f64,
    /// Body length along the heading, m.
    pub length: f64,
    /// Body width, m.
    pub width: f64,
}

impl Default for RobotLimits {
    fn default() -> Self {
        RobotLimits {
            v_min: 0.0,
            v_max: 0.8,
            a_max: 0.6,
            w_max: 1.0,
            alpha_max: 1.5,
            length: 0.45,
            width: 0.416,
        }
    }
}

impl RobotLimits {
    /// Radius of the disc that contains the rectangular body (the planner's
    /// conservative footprint, so a free disc means a free body).
    pub fn radius(&self) -> f64 {
        0.5 * self.length.hypot(self.width)
    }

    /// Rejects non-finite or inconsistent limits, naming the field.
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("robot.v_min", self.v_min),
            ("robot.v_max", self.v_max),
            ("robot.a_max", self.a_max),
            ("robot.w_max", self.w_max),
            ("robot.alpha_max", self.alpha_max),
            ("robot.length", self.length),
            ("robot.width", self.width),
        ];
        for (f, v) in fields {
            if !v.is_finite() {
                return Err(Error::invalid(f, format!("must be finite, got {v}")));
            }
        }
        for (f, v) in &fields[1..] {
            if *v <= 0.0 {
                return Err(Error::invalid(*f, format!("must be > 0, got {v}")));
            }
        }
        if self.v_min > 0.0 || self.v_min >= self.v_max {
            return Err(Error::invalid("robot.v_min", "must be ≤ 0 and below robot.v_max"));
        }
        Ok(())
    }

    /// Clamps a commanded twist to the velocity limits and to what the
    /// accelerations allow from `(v0, w0)` within `dt`.
    pub fn clamp_command(&self, v0: f64, w0: f64, v: f64, w: f64, dt: f64) -> (f64, f64) {
        let dv = self.a_max * dt;
        let dw = self.alpha_max * dt;
        // The accelerations are physics and win: above a (lowered) top speed the robot
        // brakes toward it at `a_max` rather than jumping to it.
        let v = v.clamp(self.v_min, self.v_max).clamp(v0 - dv, v0 + dv);
        let w = w.clamp(-self.w_max, self.w_max).clamp(w0 - dw, w0 + dw);
        (v, w)
    }
}

/// Exact unicycle motion: constant (v, ω) applied for `dt` from `p`.
pub fn propagate(p: &Pose2, v: f64, w: f64, dt: f64) -> Pose2 {
    let dth = w * dt;
    let (lx, ly) = if dth.abs() < 1e-9 {
        (v * dt, 0.0)
    } else {
        let r = v / w;
        (r * dth.sin(), r * (1.0 - dth.cos()))
    };
    let (s, c) = p.theta.sin_cos();
    Pose2 {
        x: p.x + c * lx - s * ly,
        y: p.y + s * lx + c * ly,
        theta: wrap_angle(p.theta + dth),
    }
}

/// The admissible (v, ω) grid reachable from `(v0, w0)` in one step `dt`:
/// `nv × nw` values spanning the acceleration window clipped to the velocity
/// limits. Unlike the reference code, both window ends are included (the
/// original never reached its upper bound), and when the window contains a
/// stop (v = 0) or straight motion (ω = 0) that value is snapped in, so waiting
/// and driving straight are always representable.
pub fn control_window(lim: &RobotLimits, v0: f64, w0: f64, dt: f64, nv: usize, nw: usize) -> Vec<(f64, f64)> {
    let vs = axis(v0, lim.a_max * dt, lim.v_min, lim.v_max, nv);
    let ws = axis(w0, lim.alpha_max * dt, -lim.w_max, lim.w_max, nw);
    let mut out = Vec::with_capacity(vs.len() * ws.len());
    for &v in &vs {
        for &w in &ws {
            out.push((v, w));
        }
    }
    out
}

fn axis(c: f64, half: f64, lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let a = (c - half).max(lo);
    let b = (c + half).min(hi);
    // Outside [lo, hi] (a lowered top speed) the window is the one reachable value nearest it.
    let (a, b) = if a <= b {
        (a, b)
    } else if a > hi {
        (a, a)
    } else {
        (b, b)
    };
    if n <= 1 || b - a < 1e-12 {
        return vec![0.5 * (a + b)];
    }
    let mut vals: Vec<f64> = (0..n).map(|i| a + (b - a) * i as f64 / (n - 1) as f64).collect();
    if a <= 0.0 && b >= 0.0 {
        // Snap the value closest to zero onto zero.
        let k = (0..n).min_by(|&i, &j| vals[i].abs().total_cmp(&vals[j].abs())).unwrap_or(0);
        vals[k] = 0.0;
    }
    vals
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_matches_small_steps() {
        let p = Pose2::new(1.0, 2.0, 0.3);
        let exact = propagate(&p, 0.7, 0.9, 1.2);
        let mut q = p;
        for _ in 0..12000 {
            q = propagate(&q, 0.7, 0.0, 1e-4);
            q.theta = wrap_angle(q.theta + 0.9 * 1e-4);
        }
        assert!((exact.x - q.x).abs() < 1e-3 && (exact.y - q.y).abs() < 1e-3, "{exact:?} {q:?}");
        let spin = propagate(&p, 0.0, 1.0, 0.5);
        assert!((spin.x - p.x).abs() < 1e-12 && (spin.theta - 0.8).abs() < 1e-12);
    }

    #[test]
    fn window_includes_ends_and_zero() {
        let lim = RobotLimits::default();
        let c = control_window(&lim, 0.1, 0.0, 0.3, 3, 5);
        assert_eq!(c.len(), 15);
        assert!(c.iter().any(|&(v, _)| v == 0.0));
        assert!(c.iter().any(|&(_, w)| w == 0.0));
        let vmax = c.iter().map(|x| x.0).fold(f64::MIN, f64::max);
        assert!((vmax - (0.1 + lim.a_max * 0.3)).abs() < 1e-12);
    }

    #[test]
    fn above_a_lowered_top_speed_the_robot_brakes_at_its_limit_instead_of_jumping() {
        let lim = RobotLimits { v_max: 0.3, ..RobotLimits::default() };
        let dt = 0.1;
        let (v, _) = lim.clamp_command(0.8, 0.0, 0.8, 0.0, dt);
        assert!((v - (0.8 - lim.a_max * dt)).abs() < 1e-12, "{v}");
        // The planner's window from there is that one speed, not the cap.
        let c = control_window(&lim, 0.8, 0.0, 0.3, 3, 3);
        assert!(c.iter().all(|&(v, _)| (v - (0.8 - lim.a_max * 0.3)).abs() < 1e-12), "{c:?}");
        // Within the limits nothing changed: the order of the clamps does not matter there.
        let (v, w) = lim.clamp_command(0.2, 0.1, 0.9, -2.0, dt);
        assert!((v - 0.26).abs() < 1e-12 && (w - (0.1 - lim.alpha_max * dt)).abs() < 1e-12, "{v} {w}");
    }
}
