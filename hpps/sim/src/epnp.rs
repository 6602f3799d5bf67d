//! EPnP (Lepetit, Moreno-Noguer, Fua, IJCV 2009), the pose solver of Xiao's
//! baseline, implemented from the paper (the authors' code is non-commercial and
//! was not used), followed by a Gauss–Newton refinement of the full pose on the
//! reprojection error.
//!
//! Steps: control points at the centroid and one standard deviation along each
//! principal axis of the model points (3 control points when the points are
//! coplanar); barycentric coordinates α_ij; the 2n×12 (2n×9) system M·x = 0; x as a
//! combination of the N = 1…4 (1…3) eigenvectors of MᵀM with the smallest
//! eigenvalues; the betas from the preserved control-point distances (linearised
//! per N, then Gauss–Newton on the distance residuals); camera-frame points; R, t by
//! absolute orientation (Horn's quaternion method, which always gives a proper
//! rotation); keep the candidate with the lowest reprojection error; refine R, t by
//! damped Gauss–Newton on the pixel residuals. Fewer than 4 points: no pose.
use crate::linalg::{lstsq, solve, sym_eigen};
use glam::{DMat3, DQuat, DVec2, DVec3};
use hpps::camera::{Camera, CameraSetup};
use hpps::pose::Pose2;

/// A camera pose from PnP: p_cam = R·p_model + t.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PnpPose {
    /// Rotation, model frame to camera frame.
    pub r: DMat3,
    /// Translation: the model origin in the camera frame, metres.
    pub t: DVec3,
    /// Mean reprojection error over the input points, pixels.
    pub reproj_err: f64,
}

impl PnpPose {
    /// The model frame's pose in the robot base frame, reduced to SE(2): the
    /// model origin's (x, y) and the heading of the model's +x axis. Also returns
    /// the origin height and the tilt of the model's z axis from vertical (rad),
    /// which EPnP does not constrain.
    pub fn to_base(&self, setup: &CameraSetup) -> (Pose2, f64, f64) {
        let rb = setup.mount.rotation_cam_to_base();
        let r = rb * self.r;
        let t = setup.mount.cam_to_base(self.t);
        let theta = r.x_axis.y.atan2(r.x_axis.x);
        let tilt = r.z_axis.z.clamp(-1.0, 1.0).acos();
        (Pose2::new(t.x, t.y, theta), t.z, tilt)
    }
}

/// Solves PnP for model points `world` (any frame) seen at `pixels`. Returns
/// `None` with fewer than 4 points, mismatched lengths, non-finite input, (near-)
/// collinear points, or when no candidate puts the points in front of the camera.
pub fn solve_epnp(world: &[DVec3], pixels: &[DVec2], cam: &Camera) -> Option<PnpPose> {
    let n = world.len();
    if n < 4 || pixels.len() != n {
        return None;
    }
    if world.iter().any(|p| !p.is_finite()) || pixels.iter().any(|p| !p.is_finite()) {
        return None;
    }
    // 1. Control points from PCA of the model points.
    let c0 = world.iter().copied().sum::<DVec3>() / n as f64;
    let mut cov = [0.0; 9];
    for p in world {
        let d = *p - c0;
        let a = d.to_array();
        for r in 0..3 {
            for c in 0..3 {
                cov[r * 3 + c] += a[r] * a[c] / n as f64;
            }
        }
    }
    let (vals, vecs) = sym_eigen(&cov, 3); // ascending
    let l1 = vals[2];
    if l1.is_nan() || l1 <= 1e-12 || vals[1] / l1 < 1e-8 {
        return None; // all points (nearly) on a line or at one point
    }
    let planar = vals[0] / l1 < 1e-8;
    let axes: Vec<(DVec3, f64)> = [2usize, 1, 0]
        .iter()
        .take(if planar { 2 } else { 3 })
        .map(|&k| (DVec3::new(vecs[k][0], vecs[k][1], vecs[k][2]), vals[k].max(0.0).sqrt()))
        .collect();
    let nc = axes.len() + 1; // number of control points
    let mut ctrl_w = vec![c0];
    ctrl_w.extend(axes.iter().map(|(e, s)| c0 + *e * *s));
    // 2. Barycentric coordinates (the axes are orthonormal, so C⁻¹ is explicit).
    let alphas: Vec<Vec<f64>> = world
        .iter()
        .map(|p| {
            let d = *p - c0;
            let mut a: Vec<f64> = axes.iter().map(|(e, s)| e.dot(d) / s).collect();
            let a0 = 1.0 - a.iter().sum::<f64>();
            a.insert(0, a0);
            a
        })
        .collect();
    // 3. M (2n × 3nc) and MᵀM.
    let dim = 3 * nc;
    let mut mtm = vec![0.0; dim * dim];
    let mut row = vec![0.0; dim];
    for (i, a) in alphas.iter().enumerate() {
        for which in 0..2 {
            row.iter_mut().for_each(|v| *v = 0.0);
            for j in 0..nc {
                if which == 0 {
                    row[3 * j] = a[j] * cam.fx;
                    row[3 * j + 2] = a[j] * (cam.cx - pixels[i].x);
                } else {
                    row[3 * j + 1] = a[j] * cam.fy;
                    row[3 * j + 2] = a[j] * (cam.cy - pixels[i].y);
                }
            }
            for r in 0..dim {
                if row[r] != 0.0 {
                    for c in 0..dim {
                        mtm[r * dim + c] += row[r] * row[c];
                    }
                }
            }
        }
    }
    // 4. Null-space basis: eigenvectors of the smallest eigenvalues.
    let (_, evecs) = sym_eigen(&mtm, dim);
    let nb = nc; // 4 betas (non-planar) or 3 (planar)
    let basis: Vec<Vec<DVec3>> = (0..nb)
        .map(|k| (0..nc).map(|j| DVec3::new(evecs[k][3 * j], evecs[k][3 * j + 1], evecs[k][3 * j + 2])).collect())
        .collect();
    // 5. Distance constraints: pairs of control points.
    let pairs: Vec<(usize, usize)> = (0..nc).flat_map(|a| (a + 1..nc).map(move |b| (a, b))).collect();
    let rho: Vec<f64> = pairs.iter().map(|&(a, b)| (ctrl_w[a] - ctrl_w[b]).length_squared()).collect();
    // d[p][k] = v_k[a] − v_k[b] for pair p.
    let diffs: Vec<Vec<DVec3>> =
        pairs.iter().map(|&(a, b)| (0..nb).map(|k| basis[k][a] - basis[k][b]).collect()).collect();
    // Products β_kβ_l (k ≤ l) in the order 11, 12, 22, 13, 23, 33, 14, 24, 34, 44.
    let prods: Vec<(usize, usize)> = (0..nb).flat_map(|l| (0..=l).map(move |k| (k, l))).collect();
    let lrow = |p: usize, k: usize, l: usize| {
        let d = diffs[p][k].dot(diffs[p][l]);
        if k == l {
            d
        } else {
            2.0 * d
        }
    };
    let np = pairs.len();
    let solve_subset = |subset: &[(usize, usize)]| -> Option<Vec<f64>> {
        let cols = subset.len();
        let mut a = vec![0.0; np * cols];
        for p in 0..np {
            for (c, &(k, l)) in subset.iter().enumerate() {
                a[p * cols + c] = lrow(p, k, l);
            }
        }
        lstsq(&a, &rho, np, cols)
    };
    let mut inits: Vec<Vec<f64>> = vec![];
    // N = 1.
    if let Some(x) = solve_subset(&[(0, 0)]) {
        inits.push(pad(vec![x[0].abs().sqrt()], nb));
    }
    // N = 2.
    if let Some(x) = solve_subset(&[(0, 0), (0, 1), (1, 1)]) {
        let b1 = x[0].abs().sqrt();
        let b2 = x[2].abs().sqrt() * if x[1] * x[0].signum() < 0.0 { -1.0 } else { 1.0 };
        inits.push(pad(vec![b1, b2], nb));
    }
    if !planar {
        // N = 3: six equations, six unknowns.
        if let Some(x) = solve_subset(&prods[..6]) {
            let b1 = x[0].abs().sqrt();
            let s = x[0].signum();
            let b2 = x[2].abs().sqrt() * if x[1] * s < 0.0 { -1.0 } else { 1.0 };
            let b3 = x[5].abs().sqrt() * if x[3] * s < 0.0 { -1.0 } else { 1.0 };
            inits.push(pad(vec![b1, b2, b3], nb));
        }
        // N = 4, linearised on β11, β12, β13, β14.
        if let Some(x) = solve_subset(&[(0, 0), (0, 1), (0, 2), (0, 3)]) {
            let b1 = x[0].abs().sqrt();
            if b1 > 0.0 {
                let s = x[0].signum();
                inits.push(vec![b1, s * x[1] / b1, s * x[2] / b1, s * x[3] / b1]);
            }
        }
    }
    // 6–8. Refine betas, recover the pose, keep the best.
    let mut best: Option<PnpPose> = None;
    for init in inits {
        let betas = gauss_newton_betas(init, &diffs, &rho);
        let ctrl_c: Vec<DVec3> = (0..nc).map(|j| (0..nb).map(|k| basis[k][j] * betas[k]).sum::<DVec3>()).collect();
        let mut pc: Vec<DVec3> = alphas.iter().map(|a| (0..nc).map(|j| ctrl_c[j] * a[j]).sum::<DVec3>()).collect();
        let front = pc.iter().filter(|p| p.z > 0.0).count();
        if front * 2 < n {
            pc.iter_mut().for_each(|p| *p = -*p);
        }
        let Some((r, t)) = absolute_orientation(world, &pc) else { continue };
        let Some(err) = reproj_error(world, pixels, cam, &r, t) else { continue };
        if best.as_ref().is_none_or(|b| err < b.reproj_err) {
            best = Some(PnpPose { r, t, reproj_err: err });
        }
    }
    best.map(|b| refine_pose(world, pixels, cam, b))
}

fn pad(mut v: Vec<f64>, n: usize) -> Vec<f64> {
    v.resize(n, 0.0);
    v
}

/// Gauss–Newton on Σ_p (‖Σ_k β_k d_pk‖² − ρ_p)², a few iterations (the paper uses
/// it to polish the linearised betas).
fn gauss_newton_betas(mut b: Vec<f64>, diffs: &[Vec<DVec3>], rho: &[f64]) -> Vec<f64> {
    let nb = b.len();
    for _ in 0..10 {
        let mut jtj = vec![0.0; nb * nb];
        let mut jtr = vec![0.0; nb];
        for (p, d) in diffs.iter().enumerate() {
            let v: DVec3 = (0..nb).map(|k| d[k] * b[k]).sum();
            let res = v.length_squared() - rho[p];
            let jac: Vec<f64> = (0..nb).map(|k| 2.0 * v.dot(d[k])).collect();
            for i in 0..nb {
                jtr[i] += jac[i] * res;
                for j in 0..nb {
                    jtj[i * nb + j] += jac[i] * jac[j];
                }
            }
        }
        let tr: f64 = (0..nb).map(|i| jtj[i * nb + i]).sum::<f64>().max(1e-300);
        for i in 0..nb {
            jtj[i * nb + i] += 1e-10 * tr;
        }
        let Some(step) = solve(&jtj, &jtr, nb) else { break };
        for i in 0..nb {
            b[i] -= step[i];
        }
        if step.iter().map(|s| s * s).sum::<f64>() < 1e-24 {
            break;
        }
    }
    b
}

/// R, t minimising Σ‖R·p_i + t − q_i‖² (Horn 1987, unit quaternions).
pub fn absolute_orientation(p: &[DVec3], q: &[DVec3]) -> Option<(DMat3, DVec3)> {
    let n = p.len() as f64;
    let pm = p.iter().copied().sum::<DVec3>() / n;
    let qm = q.iter().copied().sum::<DVec3>() / n;
    let mut s = [[0.0; 3]; 3];
    for (a, b) in p.iter().zip(q) {
        let (a, b) = ((*a - pm).to_array(), (*b - qm).to_array());
        for r in 0..3 {
            for c in 0..3 {
                s[r][c] += a[r] * b[c];
            }
        }
    }
    let (sxx, sxy, sxz) = (s[0][0], s[0][1], s[0][2]);
    let (syx, syy, syz) = (s[1][0], s[1][1], s[1][2]);
    let (szx, szy, szz) = (s[2][0], s[2][1], s[2][2]);
    let nmat = [
        sxx + syy + szz,
        syz - szy,
        szx - sxz,
        sxy - syx,
        syz - szy,
        sxx - syy - szz,
        sxy + syx,
        szx + sxz,
        szx - sxz,
        sxy + syx,
        -sxx + syy - szz,
        syz + szy,
        sxy - syx,
        szx + sxz,
        syz + szy,
        -sxx - syy + szz,
    ];
    if nmat.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let (_, vecs) = sym_eigen(&nmat, 4);
    let e = &vecs[3];
    let quat = DQuat::from_xyzw(e[1], e[2], e[3], e[0]).normalize();
    if !quat.is_finite() {
        return None;
    }
    let r = DMat3::from_quat(quat);
    Some((r, qm - r * pm))
}

/// Mean pixel reprojection error; `None` if a point falls behind the camera.
pub fn reproj_error(world: &[DVec3], pixels: &[DVec2], cam: &Camera, r: &DMat3, t: DVec3) -> Option<f64> {
    let mut sum = 0.0;
    for (p, px) in world.iter().zip(pixels) {
        let q = cam.project(*r * *p + t)?;
        sum += (q - *px).length();
    }
    Some(sum / world.len() as f64)
}

/// Damped Gauss–Newton on the pixel residuals over (rotation increment ω, t):
/// R ← exp([ω]×)·R, t ← t + δt. Keeps a step only if it lowers the error.
fn refine_pose(world: &[DVec3], pixels: &[DVec2], cam: &Camera, start: PnpPose) -> PnpPose {
    let sq = |r: &DMat3, t: DVec3| -> Option<f64> {
        let mut s = 0.0;
        for (p, px) in world.iter().zip(pixels) {
            s += (cam.project(*r * *p + t)? - *px).length_squared();
        }
        Some(s)
    };
    let (mut r, mut t) = (start.r, start.t);
    let Some(mut cost) = sq(&r, t) else { return start };
    let mut damping = 1e-3;
    for _ in 0..20 {
        let mut jtj = [0.0; 36];
        let mut jtr = [0.0; 6];
        for (p, px) in world.iter().zip(pixels) {
            let rp = r * *p;
            let c = rp + t;
            if c.z <= 1e-9 {
                return start;
            }
            let (iz, iz2) = (1.0 / c.z, 1.0 / (c.z * c.z));
            let du = [cam.fx * iz, 0.0, -cam.fx * c.x * iz2];
            let dv = [0.0, cam.fy * iz, -cam.fy * c.y * iz2];
            let res = [cam.fx * c.x * iz + cam.cx - px.x, cam.fy * c.y * iz + cam.cy - px.y];
            // d c / d ω = −[rp]×, d c / d t = I.
            let cross = [[0.0, rp.z, -rp.y], [-rp.z, 0.0, rp.x], [rp.y, -rp.x, 0.0]];
            for (k, drow) in [du, dv].iter().enumerate() {
                let mut j = [0.0; 6];
                for a in 0..3 {
                    j[a] = (0..3).map(|m| drow[m] * cross[m][a]).sum();
                    j[3 + a] = drow[a];
                }
                for a in 0..6 {
                    jtr[a] += j[a] * res[k];
                    for b in 0..6 {
                        jtj[a * 6 + b] += j[a] * j[b];
                    }
                }
            }
        }
        let mut improved = false;
        for _ in 0..8 {
            let mut a = jtj;
            for i in 0..6 {
                a[i * 6 + i] *= 1.0 + damping;
                a[i * 6 + i] += 1e-12;
            }
            let Some(step) = solve(&a, &jtr, 6) else { break };
            let w = DVec3::new(-step[0], -step[1], -step[2]);
            let dr =
                if w.length() > 1e-15 { DMat3::from_axis_angle(w.normalize(), w.length()) } else { DMat3::IDENTITY };
            let (r2, t2) = (dr * r, t - DVec3::new(step[3], step[4], step[5]));
            match sq(&r2, t2) {
                Some(c2) if c2 < cost => {
                    let small = cost - c2 < 1e-14 * cost.max(1e-300);
                    r = r2;
                    t = t2;
                    cost = c2;
                    damping = (damping * 0.3).max(1e-9);
                    improved = !small;
                    break;
                }
                _ => damping *= 10.0,
            }
        }
        if !improved {
            break;
        }
    }
    match reproj_error(world, pixels, cam, &r, t) {
        Some(e) if e <= start.reproj_err => PnpPose { r, t, reproj_err: e },
        _ => start,
    }
}
