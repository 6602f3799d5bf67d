//! Scene description and sampling: which trolleys (pose, idle/occupied, look), which
//! people, pillars and barriers, the room and the light. A `Scene` is plain data in
//! the world frame; [`super::render()`] draws it from a robot pose.
use super::background::{Blob, Room};
use super::mesh::Mesh;
use super::props::{barrier_mesh, person_mesh, pillar_mesh, place, PersonStyle};
use super::raster::Light;
use super::rng::Rng;
use super::trolley_mesh::{luggage_mesh, trolley_mesh, TrolleyStyle};
use super::view::View;
use glam::{DMat3, DVec3, Mat3, Vec2, Vec3};
use hpps::camera::CameraSetup;
use hpps::pose::Pose2;
use hpps::trolley::TrolleyModel;

/// What the renderer needs besides the scene: the robot's camera and the trolley model.
#[derive(Clone, Debug)]
pub struct SynthConfig {
    /// Camera intrinsics and its mount on the robot base.
    pub setup: CameraSetup,
    /// The trolley model the meshes and keypoint labels are built to.
    pub model: TrolleyModel,
    /// Standard deviation of per-pixel sensor noise, in [0, 1] colour units.
    pub noise: f32,
    /// Trolleys with fewer visible pixels than this are not labelled for detection.
    pub min_visible_pixels: u64,
    /// Per-image camera-mount variation for datasets, 0 (none) to 1: height ±30 %,
    /// pitch ±0.1 rad, roll ±0.03 rad at 1. Makes trained networks less tied to one rig.
    pub mount_jitter: f64,
    /// Share of dataset trolleys placed at docking range (0.85–2.5 m from the camera,
    /// half of them showing the handle end), where they overflow the image: the views
    /// the robot has in its last metres, which the wider default spread almost never
    /// draws. 0 (default) to 1.
    pub close: f64,
    /// Colour samples per pixel along each axis (1 = none, 2 = 4 samples): anti-aliasing
    /// at about (1 + n²)× the render time. Labels always come from the 1× buffers.
    pub supersample: u32,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            setup: CameraSetup::example(),
            model: TrolleyModel::default(),
            noise: 0.015,
            min_visible_pixels: 40,
            mount_jitter: 0.0,
            close: 0.0,
            supersample: 1,
        }
    }
}

impl SynthConfig {
    /// Checks camera and model; the model must have at least one keypoint.
    pub fn validate(&self) -> hpps::Result<()> {
        self.setup.validate()?;
        self.model.validate()?;
        if !(0.0..=1.0).contains(&self.mount_jitter) {
            return Err(hpps::Error::invalid("mount_jitter", format!("must be in [0, 1], got {}", self.mount_jitter)));
        }
        if !(0.0..=1.0).contains(&self.close) {
            return Err(hpps::Error::invalid("close", format!("must be in [0, 1], got {}", self.close)));
        }
        if !(1..=4).contains(&self.supersample) {
            return Err(hpps::Error::invalid("supersample", format!("must be 1 to 4, got {}", self.supersample)));
        }
        if self.setup.camera.width > 8192 || self.setup.camera.height > 8192 {
            return Err(hpps::Error::invalid(
                "camera.width/height",
                "the synthetic renderer supports images up to 8192 px",
            ));
        }
        Ok(())
    }

    /// The configuration for image `index` of a dataset: the mount varied by
    /// `mount_jitter` (deterministically from `seed` and `index`), the rest unchanged.
    pub fn for_image(&self, seed: u64, index: usize) -> SynthConfig {
        let mut c = self.clone();
        if self.mount_jitter > 0.0 {
            let mut rng = Rng::derive(seed ^ 0x006D_6F75_6E74, index as u64);
            let j = self.mount_jitter;
            let m = &mut c.setup.mount;
            m.height *= 1.0 + 0.3 * j * (2.0 * rng.f32() as f64 - 1.0);
            m.pitch += 0.1 * j * (2.0 * rng.f32() as f64 - 1.0);
            m.roll += 0.03 * j * (2.0 * rng.f32() as f64 - 1.0);
        }
        c
    }

    /// The pinhole view of the camera on a robot at `robot` (world frame).
    pub fn view(&self, robot: &Pose2) -> View {
        let m = &self.setup.mount;
        let c = &self.setup.camera;
        let r_base_world = DMat3::from_rotation_z(-robot.theta);
        let rot = m.rotation_cam_to_base().transpose() * r_base_world;
        let [px, py] = robot.transform_point([m.x, m.y]);
        View {
            rot,
            pos: DVec3::new(px, py, m.height),
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            width: c.width,
            height: c.height,
        }
    }
}

/// One trolley in the scene.
#[derive(Clone, Debug)]
pub struct TrolleyPlacement {
    /// Pose in the world frame (centre on the ground, yaw of the trolley's +x axis).
    pub pose: Pose2,
    /// Whether it carries luggage (the detector's second class).
    pub occupied: bool,
    /// Colours and panels.
    pub style: TrolleyStyle,
    /// Seed of the luggage an occupied trolley carries.
    pub luggage_seed: u64,
}

/// One person: ground position, heading, look.
#[derive(Clone, Debug)]
pub struct PersonPlacement {
    /// Ground position x, world frame, metres.
    pub x: f32,
    /// Ground position y, world frame, metres.
    pub y: f32,
    /// Heading, radians CCW from world +x.
    pub yaw: f32,
    /// Look and walking pose.
    pub style: PersonStyle,
}

/// A static prop (pillar or barrier) built from its seed.
#[derive(Clone, Debug)]
pub struct PropPlacement {
    /// Ground position x, world frame, metres.
    pub x: f32,
    /// Ground position y, world frame, metres.
    pub y: f32,
    /// Heading of the prop's +x axis, radians CCW from world +x.
    pub yaw: f32,
    /// Pillar or barrier.
    pub kind: PropKind,
    /// Seed of its look (colours, size).
    pub seed: u64,
}

/// Which static prop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PropKind {
    /// A square or round pillar from the floor to the ceiling.
    Pillar,
    /// Two queue-barrier posts along the prop's +x with a belt between them.
    Barrier {
        /// Post-to-post distance, metres.
        belt: f32,
    },
}

/// Everything in one scene, in the world frame.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Floor, walls, ceiling (or the outdoor version).
    pub room: Room,
    /// The lighting of every surface.
    pub light: Light,
    /// Trolleys; trolley `i` has id-buffer value [`trolley_id`]`(i)`.
    pub trolleys: Vec<TrolleyPlacement>,
    /// People (occluders).
    pub people: Vec<PersonPlacement>,
    /// Pillars and barriers (occluders).
    pub props: Vec<PropPlacement>,
    /// Seed of the sensor noise.
    pub noise_seed: u64,
}

/// What an object in the id buffer is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObjectKind {
    /// Index into `Scene::trolleys`.
    Trolley(usize),
    /// Index into `Scene::people`.
    Person(usize),
    /// Index into `Scene::props`.
    Prop(usize),
}

/// Id-buffer value of trolley `i` and its luggage (trolleys are 1..=N, people from
/// 2000, props from 3000).
pub fn trolley_id(i: usize) -> u16 {
    (i + 1) as u16
}

/// A mesh with its id, ready for the rasteriser.
pub struct Object {
    /// Id-buffer value (see [`trolley_id`]).
    pub id: u16,
    /// Which scene object it is.
    pub kind: ObjectKind,
    /// Its triangles in the world frame.
    pub mesh: Mesh,
}

impl Scene {
    /// An empty room with default light: the base for hand-built test scenes.
    pub fn empty(seed: u64) -> Scene {
        let mut rng = Rng::new(seed);
        Scene {
            room: Room::random(&mut rng),
            light: Light::default(),
            trolleys: Vec::new(),
            people: Vec::new(),
            props: Vec::new(),
            noise_seed: seed,
        }
    }

    /// Adds a trolley at a world pose with a random look; returns its index.
    pub fn add_trolley(&mut self, pose: Pose2, occupied: bool, seed: u64) -> usize {
        let mut rng = Rng::new(seed);
        self.trolleys.push(TrolleyPlacement {
            pose,
            occupied,
            style: TrolleyStyle::random(&mut rng),
            luggage_seed: rng.next_u64(),
        });
        self.trolleys.len() - 1
    }

    /// Adds a standing person; returns its index.
    pub fn add_person(&mut self, x: f32, y: f32, yaw: f32, seed: u64) -> usize {
        let mut rng = Rng::new(seed);
        let mut style = PersonStyle::random(&mut rng);
        style.stride = 0.0;
        self.people.push(PersonPlacement { x, y, yaw, style });
        self.people.len() - 1
    }

    /// Builds all meshes in the world frame, and the floor contact shadows.
    pub fn build(&self, model: &TrolleyModel) -> (Vec<Object>, Vec<Blob>) {
        let mut out = Vec::new();
        let mut blobs = Vec::new();
        let (hx, hy) = (model.body.length as f32 / 2.0, model.body.width as f32 / 2.0);
        for (i, t) in self.trolleys.iter().enumerate() {
            let r = Mat3::from_rotation_z(t.pose.theta as f32);
            let p = Vec3::new(t.pose.x as f32, t.pose.y as f32, 0.0);
            let mut m = trolley_mesh(model, &t.style);
            if t.occupied {
                // Luggage belongs to the occupied trolley (its box, pixels and visible
                // fraction), as in the paper's labels; it can still hide its keypoints.
                m.append(luggage_mesh(model, &mut Rng::new(t.luggage_seed)));
            }
            m.transform(r, p);
            out.push(Object { id: trolley_id(i), kind: ObjectKind::Trolley(i), mesh: m });
            blobs.push(Blob {
                centre: Vec2::new(p.x, p.y),
                half: Vec2::new(hx * 1.05, hy * 1.05),
                yaw: t.pose.theta as f32,
                strength: 0.35,
            });
        }
        for (i, pp) in self.people.iter().enumerate() {
            out.push(Object {
                id: 2000 + i as u16,
                kind: ObjectKind::Person(i),
                mesh: place(person_mesh(&pp.style), pp.x, pp.y, pp.yaw),
            });
            blobs.push(Blob {
                centre: Vec2::new(pp.x, pp.y),
                half: Vec2::splat(0.28),
                yaw: 0.0,
                strength: 0.4,
            });
        }
        for (i, pr) in self.props.iter().enumerate() {
            let mut rng = Rng::new(pr.seed);
            let (mesh, half) = match pr.kind {
                PropKind::Pillar => (pillar_mesh(&mut rng, self.room.ceiling), Vec2::splat(0.7)),
                PropKind::Barrier { belt } => {
                    let colour =
                        *rng.pick(&[Vec3::new(0.1, 0.15, 0.5), Vec3::new(0.6, 0.1, 0.1), Vec3::new(0.1, 0.1, 0.1)]);
                    (barrier_mesh(belt, colour), Vec2::splat(0.2))
                }
            };
            out.push(Object {
                id: 3000 + i as u16,
                kind: ObjectKind::Prop(i),
                mesh: place(mesh, pr.x, pr.y, pr.yaw),
            });
            blobs.push(Blob {
                centre: Vec2::new(pr.x, pr.y),
                half,
                yaw: pr.yaw,
                strength: 0.25,
            });
        }
        (out, blobs)
    }

    /// A random dataset scene seen from a robot at the world origin facing +x:
    /// 0–3 trolleys (idle or occupied) in view, people and pillars placed on purpose
    /// between camera and trolleys so every visibility level occurs, plus clutter;
    /// 15 % of scenes are clean (idle trolleys only, no people or props).
    pub fn random(cfg: &SynthConfig, seed: u64) -> Scene {
        let mut rng = Rng::new(seed);
        let outdoor = rng.chance(0.25);
        let room = if outdoor { Room::random_outdoor(&mut rng) } else { Room::random(&mut rng) };
        let mut light = random_light(&mut rng);
        if outdoor {
            light.diffuse *= 1.4;
        }
        // A few clean scenes (idle trolleys, no occluders) for the paper's count rows.
        let clean = rng.chance(0.15);
        let mut scene = Scene {
            room,
            light,
            trolleys: Vec::new(),
            people: Vec::new(),
            props: Vec::new(),
            noise_seed: rng.next_u64(),
        };
        let cam = &cfg.setup.camera;
        let half_fov = ((cam.width as f64 * 0.5) / cam.fx).atan() as f32;
        let (hx, _) = (cfg.model.body.length as f32 / 2.0, cfg.model.body.width as f32 / 2.0);
        let weights = [0.08f32, 0.32, 0.27, 0.33];
        let mut u = rng.f32();
        let mut n = 3;
        for (k, w) in weights.iter().enumerate() {
            if u < *w {
                n = k;
                break;
            }
            u -= w;
        }
        let inside = |room: &Room, x: f32, y: f32, margin: f32| {
            x > room.x_range[0] + margin
                && x < room.x_range[1] - margin
                && y > room.y_range[0] + margin
                && y < room.y_range[1] - margin
        };
        let mut taken: Vec<(Vec2, f32)> = Vec::new();
        // `near`: how close to the camera an object may stand (the robot's own body).
        let free_near = |taken: &Vec<(Vec2, f32)>, p: Vec2, r: f32, near: f32| {
            taken.iter().all(|(q, rq)| (p - *q).length() > r + rq) && p.length() > near
        };
        let free = |taken: &Vec<(Vec2, f32)>, p: Vec2, r: f32| free_near(taken, p, r, r + 0.6);
        for _ in 0..n {
            let row = !scene.trolleys.is_empty() && rng.chance(0.25);
            let close = !row && cfg.close > 0.0 && rng.chance(cfg.close as f32);
            for _ in 0..40 {
                let (p, yaw) = if close {
                    // Docking range: the grasp pose is 0.95 m from the centre with the
                    // handle towards the camera (viewing-ray yaw 0), so half of these
                    // are drawn around it.
                    let d = rng.range(0.85, 2.5);
                    let b = rng.range(-0.8, 0.8) * half_fov;
                    let alpha = if rng.chance(0.5) {
                        rng.range(-0.7, 0.7)
                    } else {
                        rng.range(-std::f32::consts::PI, std::f32::consts::PI)
                    };
                    (Vec2::new(d * b.cos(), d * b.sin()), b + alpha)
                } else if row {
                    // Next to the previous trolley, same heading, as trolleys are left in rows.
                    let prev = &scene.trolleys[scene.trolleys.len() - 1].pose;
                    let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
                    let off = prev.transform_point([rng.range(-0.15, 0.15) as f64, side * rng.range(0.6, 0.75) as f64]);
                    (Vec2::new(off[0] as f32, off[1] as f32), prev.theta as f32 + rng.range(-0.15, 0.15))
                } else {
                    let d = 1.4 + 7.6 * rng.f32().powf(1.3);
                    let b = rng.range(-1.1, 1.1) * half_fov;
                    (Vec2::new(d * b.cos(), d * b.sin()), rng.range(-std::f32::consts::PI, std::f32::consts::PI))
                };
                let near = if close { 0.8 } else { 1.07 };
                if p.x < near || !inside(&scene.room, p.x, p.y, 0.8) || !free_near(&taken, p, 0.47, near) {
                    continue;
                }
                taken.push((p, 0.47));
                let occupied = !clean && rng.chance(0.45);
                let s = rng.next_u64();
                let idx = scene.add_trolley(Pose2::new(p.x as f64, p.y as f64, yaw as f64), occupied, s);
                if occupied && rng.chance(0.35) {
                    // Someone pushing it, standing behind the handle.
                    let pose = scene.trolleys[idx].pose;
                    let q = pose.transform_point([-(hx as f64) - 0.38, rng.range(-0.1, 0.1) as f64]);
                    let q = Vec2::new(q[0] as f32, q[1] as f32);
                    if free(&taken, q, 0.25) {
                        taken.push((q, 0.25));
                        let mut st = PersonStyle::random(&mut rng);
                        st.stride *= 0.5;
                        scene.people.push(PersonPlacement { x: q.x, y: q.y, yaw: pose.theta as f32, style: st });
                    }
                }
                break;
            }
        }
        if clean {
            return scene;
        }
        // Occluders on the line of sight to each trolley.
        for i in 0..scene.trolleys.len() {
            if !rng.chance(0.6) {
                continue;
            }
            let t = Vec2::new(scene.trolleys[i].pose.x as f32, scene.trolleys[i].pose.y as f32);
            let pillar = rng.chance(0.25);
            let r = if pillar { 0.55 } else { 0.25 };
            for _ in 0..20 {
                let f = rng.range(0.3, 0.85);
                let perp = Vec2::new(-t.y, t.x).normalize_or_zero();
                let q = t * f + perp * rng.range(-0.6, 0.6);
                if !free(&taken, q, r) || q.length() < 1.8 {
                    continue;
                }
                taken.push((q, r));
                if pillar {
                    scene.props.push(PropPlacement {
                        x: q.x,
                        y: q.y,
                        yaw: rng.range(0.0, 1.6),
                        kind: PropKind::Pillar,
                        seed: rng.next_u64(),
                    });
                } else {
                    scene.people.push(PersonPlacement {
                        x: q.x,
                        y: q.y,
                        yaw: rng.range(-std::f32::consts::PI, std::f32::consts::PI),
                        style: PersonStyle::random(&mut rng),
                    });
                }
                break;
            }
        }
        // Background people, pillars and a queue barrier.
        for _ in 0..rng.int(0, 4) {
            let d = rng.range(2.0, 14.0);
            let b = rng.range(-1.3, 1.3) * half_fov;
            let q = Vec2::new(d * b.cos(), d * b.sin());
            if inside(&scene.room, q.x, q.y, 0.4) && free(&taken, q, 0.25) {
                taken.push((q, 0.25));
                scene.people.push(PersonPlacement {
                    x: q.x,
                    y: q.y,
                    yaw: rng.range(-std::f32::consts::PI, std::f32::consts::PI),
                    style: PersonStyle::random(&mut rng),
                });
            }
        }
        for _ in 0..rng.int(0, 2) {
            let d = rng.range(3.0, 15.0);
            let b = rng.range(-1.5, 1.5) * half_fov;
            let q = Vec2::new(d * b.cos(), d * b.sin());
            if inside(&scene.room, q.x, q.y, 0.6) && free(&taken, q, 0.55) {
                taken.push((q, 0.55));
                scene.props.push(PropPlacement {
                    x: q.x,
                    y: q.y,
                    yaw: rng.range(0.0, 1.6),
                    kind: PropKind::Pillar,
                    seed: rng.next_u64(),
                });
            }
        }
        if rng.chance(0.3) {
            let d = rng.range(3.0, 12.0);
            let b = rng.range(-1.0, 1.0) * half_fov;
            let yaw = rng.range(-std::f32::consts::PI, std::f32::consts::PI);
            let start = Vec2::new(d * b.cos(), d * b.sin());
            for k in 0..rng.int(1, 3) {
                let q = start + Vec2::new(yaw.cos(), yaw.sin()) * (k as f32 * 1.5);
                let mid = q + Vec2::new(yaw.cos(), yaw.sin()) * 0.75;
                if inside(&scene.room, q.x, q.y, 0.4) && free(&taken, mid, 0.8) {
                    scene.props.push(PropPlacement {
                        x: q.x,
                        y: q.y,
                        yaw,
                        kind: PropKind::Barrier { belt: 1.5 },
                        seed: rng.next_u64(),
                    });
                }
            }
        }
        scene
    }
}

/// Random indoor lighting: light direction, ambient/diffuse balance, colour temperature
/// and exposure.
pub(crate) fn random_light(rng: &mut Rng) -> Light {
    let az = rng.range(0.0, std::f32::consts::TAU);
    let el = rng.range(0.5, 1.4);
    let warm = rng.range(-0.08, 0.08);
    let exposure = rng.range(0.8, 1.15);
    Light {
        dir: Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()),
        ambient: rng.range(0.45, 0.7),
        diffuse: rng.range(0.3, 0.55),
        tint: Vec3::new(1.0 + warm, 1.0, 1.0 - warm) * exposure,
    }
}
