//! Approach sequences for the demo: the robot drives from its start pose towards an
//! idle trolley that two chatting people partly hide, with an occupied trolley next
//! to it and a pedestrian crossing. Every frame comes with its ground truth.
use super::background::Room;
use super::dataset::{check_output_dir, mkdir, save_png, write, write_setup};
use super::props::PersonStyle;
use super::render::{render, Rendered};
use super::rng::Rng;
use super::scene::{random_light, PersonPlacement, PropKind, PropPlacement, Scene, SynthConfig};
use hpps::error::Result;
use hpps::odometry::{odometry_line, pose_at, stamp_line, FrameStamp, OdometrySample};
use hpps::pose::{wrap_angle, Pose2};
use serde_json::json;
use std::path::Path;

/// A scripted approach. Frame `k` is taken at time `k * dt` from `robot_poses[k]`.
#[derive(Clone, Debug)]
pub struct ApproachSequence {
    /// The static scene (people at their frame-0 positions).
    pub scene: Scene,
    /// Index in `scene.trolleys` of the idle trolley the robot goes for.
    pub target: usize,
    /// Index in `scene.trolleys` of the occupied trolley beside it.
    pub distractor: usize,
    /// Robot base pose in the world frame for every frame.
    pub robot_poses: Vec<Pose2>,
    /// Seconds between frames.
    pub dt: f64,
    /// The crossing pedestrian: index in `scene.people`, and its velocity (m/s, world).
    pub walker: Option<(usize, [f32; 2])>,
}

impl ApproachSequence {
    /// Builds the scenario for `frames` frames (≥ 2) from `seed`. The robot starts at
    /// the world origin, drives past the chatting people and stops 2.0 m behind the target's handle, facing it.
    pub fn new(cfg: &SynthConfig, frames: usize, seed: u64) -> Result<Self> {
        cfg.validate()?;
        if frames < 2 {
            return Err(hpps::Error::invalid(
                "--approach",
                format!("a sequence needs at least 2 frames, got {frames}"),
            ));
        }
        let mut rng = Rng::new(seed);
        let mut room = Room::random(&mut rng);
        room.x_range = [-4.0, rng.range(16.0, 24.0)];
        room.y_range = [rng.range(-10.0, -6.0), rng.range(6.0, 10.0)];
        let light = random_light(&mut rng);
        let mut scene = Scene {
            room,
            light,
            trolleys: Vec::new(),
            people: Vec::new(),
            props: Vec::new(),
            noise_seed: rng.next_u64(),
        };
        let hx = cfg.model.body.length / 2.0;
        let tx = rng.range(6.5, 8.0) as f64;
        let ty = rng.range(-0.6, 0.6) as f64;

        // The occupied trolley stands on `side`; the target is turned so that the spot
        // behind its handle lies on the other side of the line of sight.
        let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
        let tyaw = side * rng.range(0.25, 0.4) as f64;
        let target_pose = Pose2::new(tx, ty, tyaw);
        let s = rng.next_u64();
        let target = scene.add_trolley(target_pose, false, s);
        let d_pose = target_pose.compose(&Pose2::new(
            rng.range(-0.2, 0.2) as f64,
            side * rng.range(0.85, 1.1) as f64,
            rng.range(-0.3, 0.3) as f64,
        ));
        let s = rng.next_u64();
        let distractor = scene.add_trolley(d_pose, true, s);
        // Two people chatting half way there, the nearer one on the line of
        // sight so that it hides part of the target from the start, the other beside it.
        let f = rng.range(0.45, 0.55) as f64;
        let los = [tx / (tx * tx + ty * ty).sqrt(), ty / (tx * tx + ty * ty).sqrt()];
        let perp = [-los[1], los[0]];
        let (px, py) = (tx * f, ty * f);
        for (off, face) in [(side * rng.range(-0.05, 0.1) as f64, 1.0f32), (side * 0.75, -1.0)] {
            let mut st = PersonStyle::random(&mut rng);
            st.stride = 0.0;
            // Facing each other: the first looks along +perp·side, the second back.
            let yaw =
                (perp[1] * side).atan2(perp[0] * side) as f32 + if face < 0.0 { std::f32::consts::PI } else { 0.0 };
            let (x, y) = (px + perp[0] * off, py + perp[1] * off);
            scene.people.push(PersonPlacement {
                x: x as f32,
                y: y as f32,
                yaw: yaw + rng.range(-0.3, 0.3),
                style: st,
            });
        }
        // A pedestrian crossing in front of the trolleys.
        let mut st = PersonStyle::random(&mut rng);
        st.stride = 0.35;
        let wx = rng.range(3.0, 5.0);
        let dir = if rng.chance(0.5) { 1.0f32 } else { -1.0 };
        scene.people.push(PersonPlacement {
            x: wx,
            y: -dir * 4.0,
            yaw: dir * std::f32::consts::FRAC_PI_2,
            style: st,
        });
        let walker = Some((scene.people.len() - 1, [0.0, dir * 1.1]));
        // Pillars and a barrier away from the path.
        for k in 0..2 {
            let y = if k == 0 { rng.range(2.5, 4.0) } else { rng.range(-4.0, -2.5) };
            scene.props.push(PropPlacement {
                x: rng.range(5.0, 11.0),
                y,
                yaw: 0.0,
                kind: PropKind::Pillar,
                seed: rng.next_u64(),
            });
        }
        scene.props.push(PropPlacement {
            x: rng.range(10.0, 13.0),
            y: rng.range(-3.0, 1.0),
            yaw: 1.57,
            kind: PropKind::Barrier { belt: 1.5 },
            seed: rng.next_u64(),
        });

        // Robot path: a cubic Hermite curve from the start (facing the spot) to 2 m
        // behind the handle (where the handle is still in view; docking itself is done
        // by other sensors), passing the people on their open side, sampled at
        // constant speed with a smooth stop.
        let goal = target_pose.compose(&Pose2::new(-hx - 2.0, 0.0, 0.0));
        let h0 = goal.y.atan2(goal.x);
        let l = goal.x.hypot(goal.y) * 0.6;
        let curve = |t: f64| {
            let (t2, t3) = (t * t, t * t * t);
            let (b, c, d) = (t3 - 2.0 * t2 + t, -2.0 * t3 + 3.0 * t2, t3 - t2);
            [
                b * l * h0.cos() + c * goal.x + d * l * goal.theta.cos(),
                b * l * h0.sin() + c * goal.y + d * l * goal.theta.sin(),
            ]
        };
        let pts: Vec<[f64; 2]> = (0..=2000).map(|i| curve(i as f64 / 2000.0)).collect();
        let mut cum = vec![0.0f64; pts.len()];
        for i in 1..pts.len() {
            cum[i] = cum[i - 1] + ((pts[i][0] - pts[i - 1][0]).powi(2) + (pts[i][1] - pts[i - 1][1]).powi(2)).sqrt();
        }
        let total = cum[cum.len() - 1];
        let mut robot_poses = Vec::with_capacity(frames);
        let mut j = 0usize;
        for k in 0..frames {
            let s = k as f64 / (frames - 1) as f64;
            // Constant speed, then slowing over the last fifth (continuous speed).
            let e =
                if s < 0.8 { s / 0.9 } else { 0.8 / 0.9 + (1.0 - 0.8 / 0.9) * (1.0 - (1.0 - (s - 0.8) / 0.2).powi(2)) };
            let want = e.min(1.0) * total;
            while j + 1 < pts.len() - 1 && cum[j + 1] < want {
                j += 1;
            }
            let (a, b) = (pts[j], pts[(j + 1).min(pts.len() - 1)]);
            let th = if k == 0 {
                h0
            } else if k == frames - 1 {
                goal.theta
            } else {
                (b[1] - a[1]).atan2(b[0] - a[0])
            };
            let (x, y) = if k == frames - 1 { (goal.x, goal.y) } else { (a[0], a[1]) };
            robot_poses.push(Pose2::new(x, y, wrap_angle(th)));
        }
        // About 0.5 m/s on the constant-speed part.
        let dt = (total / 0.5) / (frames - 1) as f64 / 0.9;
        Ok(ApproachSequence { scene, target, distractor, robot_poses, dt, walker })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.robot_poses.len()
    }

    /// Whether there are no frames (never, for a sequence from [`ApproachSequence::new`]).
    pub fn is_empty(&self) -> bool {
        self.robot_poses.is_empty()
    }

    /// The scene at frame `k`: the walker moved, the sensor noise re-drawn.
    pub fn scene_at(&self, k: usize) -> Scene {
        let mut s = self.scene.clone();
        if let Some((i, v)) = self.walker {
            let t = (k as f64 * self.dt) as f32;
            let p = &mut s.people[i];
            p.x += v[0] * t;
            p.y += v[1] * t;
            p.style.phase += t * 5.5;
        }
        s.noise_seed = Rng::derive(self.scene.noise_seed, k as u64).next_u64();
        s
    }

    /// Renders frame `k` (clamped to the last frame).
    pub fn render(&self, cfg: &SynthConfig, k: usize) -> Rendered {
        let k = k.min(self.len().saturating_sub(1));
        render(cfg, &self.scene_at(k), &self.robot_poses[k])
    }
}

/// Wheel-odometry noise of an approach sequence: a scale error and a yaw drift per metre drawn
/// once per sequence (the systematic part: wheel radius, track width), plus white noise on
/// every increment. All standard deviations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryNoise {
    /// Odometry samples per second.
    pub rate_hz: f64,
    /// Translation scale error of the whole sequence (fraction).
    pub scale: f64,
    /// Heading drift per metre driven, rad/m, for the whole sequence.
    pub yaw_per_metre: f64,
    /// Translation noise of each increment, as a fraction of it.
    pub step_translation: f64,
    /// Heading noise of each increment, rad.
    pub step_yaw: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        OdometryNoise {
            rate_hz: 20.0,
            scale: 0.01,
            yaw_per_metre: 0.005,
            step_translation: 0.02,
            step_yaw: 0.0005,
        }
    }
}

impl OdometryNoise {
    /// A one-line statement of the noise model for the sequence's README and logs.
    pub fn describe(&self) -> String {
        format!(
            "{} Hz; per sequence: translation scale N(1, {}^2), heading drift N(0, {}^2) rad/m; per increment: \
             translation x N(1, {}^2), heading + N(0, {}^2) rad; odom = world at stamp 0",
            self.rate_hz, self.scale, self.yaw_per_metre, self.step_translation, self.step_yaw
        )
    }
}

impl ApproachSequence {
    /// The true robot pose at `t` seconds (frames at `k * dt`, linear in between).
    pub fn robot_pose_at(&self, t: f64) -> Option<Pose2> {
        let samples: Vec<OdometrySample> = self
            .robot_poses
            .iter()
            .enumerate()
            .map(|(k, p)| OdometrySample { stamp: k as f64 * self.dt, pose: *p })
            .collect();
        pose_at(&samples, t)
    }

    /// Simulated wheel odometry over the sequence (robot base in the `odom` frame, which
    /// coincides with the world frame at stamp 0), seeded: the increments of the true path
    /// with `noise`. Samples run from stamp 0 to the last frame's stamp.
    pub fn odometry(&self, noise: &OdometryNoise, seed: u64) -> Vec<OdometrySample> {
        let mut rng = Rng::derive(seed, 0x0d0);
        let scale = 1.0 + noise.scale * rng.normal() as f64;
        let drift = noise.yaw_per_metre * rng.normal() as f64;
        let t_end = (self.len().saturating_sub(1)) as f64 * self.dt;
        let n = ((t_end * noise.rate_hz).ceil() as usize).max(1);
        let mut prev = self.robot_poses[0];
        let mut odom = prev;
        let mut out = vec![OdometrySample { stamp: 0.0, pose: odom }];
        for i in 1..=n {
            let t = (i as f64 / noise.rate_hz).min(t_end);
            let cur = self.robot_pose_at(t).unwrap_or(prev);
            let d = prev.inverse().compose(&cur);
            let dist = d.x.hypot(d.y);
            let f = scale * (1.0 + noise.step_translation * rng.normal() as f64);
            let dth = d.theta + drift * dist + noise.step_yaw * rng.normal() as f64;
            odom = odom.compose(&Pose2::new(d.x * f, d.y * f, dth));
            out.push(OdometrySample { stamp: t, pose: odom });
            prev = cur;
        }
        out
    }
}

/// Writes an approach sequence: `frames/NNNNNN.png`, `truth.jsonl` (one line per frame:
/// `frame`, `time`, then the [`super::ImageLabels`] fields, project pixel-centre
/// coordinates), `stamps.jsonl` and `odometry.jsonl` (the formats of [`hpps::odometry`], noise
/// [`OdometryNoise::default`]), `sequence.json`, `camera.toml`, `trolley.toml`.
pub fn write_sequence(
    cfg: &SynthConfig,
    out: &Path,
    frames: usize,
    seed: u64,
    force: bool,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ApproachSequence> {
    let seq = ApproachSequence::new(cfg, frames, seed)?;
    check_output_dir(out, force)?;
    let dir = out.join("frames");
    mkdir(&dir)?;
    write_setup(cfg, out)?;
    let mut lines = String::new();
    let mut stamps = String::new();
    for k in 0..seq.len() {
        let r = seq.render(cfg, k);
        save_png(&r.image, &dir.join(format!("{k:06}.png")))?;
        let mut v = serde_json::to_value(&r.labels).unwrap_or_default();
        if let Some(o) = v.as_object_mut() {
            o.insert("frame".into(), json!(k));
            o.insert("time".into(), json!(k as f64 * seq.dt));
            o.insert("file_name".into(), json!(format!("frames/{k:06}.png")));
        }
        lines.push_str(&serde_json::to_string(&v).unwrap_or_default());
        lines.push('\n');
        stamps.push_str(&stamp_line(&FrameStamp { frame: format!("{k:06}.png"), stamp: k as f64 * seq.dt }));
        stamps.push('\n');
        progress(k + 1, seq.len());
    }
    write(&out.join("truth.jsonl"), &lines)?;
    write(&out.join("stamps.jsonl"), &stamps)?;
    let noise = OdometryNoise::default();
    let odo: String = seq.odometry(&noise, seed).iter().map(|s| odometry_line(s) + "\n").collect();
    write(&out.join("odometry.jsonl"), &odo)?;
    let meta = json!({
        "generator": "hpps synth --approach",
        "seed": seed,
        "frames": seq.len(),
        "dt": seq.dt,
        "target_trolley": seq.target,
        "occupied_trolley": seq.distractor,
        "odometry": "odometry.jsonl (robot base_footprint in the odom frame) and stamps.jsonl; hpps track --odometry reads them",
        "odometry_noise": noise.describe(),
        "coordinates": "pixel-centre: integer coordinates are pixel centres (the project's Camera convention)",
    });
    write(&out.join("sequence.json"), &serde_json::to_string_pretty(&meta).unwrap_or_default())?;
    Ok(seq)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odometry_follows_the_path_with_bounded_drift() {
        let cfg = SynthConfig::default();
        let seq = ApproachSequence::new(&cfg, 20, 5).unwrap();
        let odo = seq.odometry(&OdometryNoise::default(), 5);
        assert_eq!(odo[0].pose, seq.robot_poses[0]);
        let last = seq.robot_poses.last().unwrap();
        let t_end = (seq.len() - 1) as f64 * seq.dt;
        let o = pose_at(&odo, t_end).unwrap();
        let path: f64 = seq.robot_poses.windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).sum();
        let err = (o.x - last.x).hypot(o.y - last.y);
        // Noisy (not the truth) but within 5 % of the distance driven.
        assert!(err > 1e-4 && err < 0.05 * path, "end error {err} m over {path} m");
        let noiseless = OdometryNoise {
            scale: 0.0,
            yaw_per_metre: 0.0,
            step_translation: 0.0,
            step_yaw: 0.0,
            ..Default::default()
        };
        let exact = pose_at(&seq.odometry(&noiseless, 5), t_end).unwrap();
        assert!((exact.x - last.x).hypot(exact.y - last.y) < 1e-9);
    }
}
