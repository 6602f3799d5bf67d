//! Scenario files: a map, the robot start, the trolley, perception noise and
//! pedestrians, in TOML. The format is documented in `scenarios/README.md`.
use hpps::error::{read_text, Error, Result};
use hpps::planner::OccupancyMap;
use hpps::pose::Pose2;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// How a pedestrian moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PedModel {
    /// Constant velocity; ignores everyone.
    Constant,
    /// Helbing social force toward its waypoints, avoiding others, the robot and walls.
    Social,
}

/// One pedestrian as written in the file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PedSpec {
    /// Start position (m).
    pub position: [f64; 2],
    /// Initial (constant model: fixed) velocity (m/s).
    #[serde(default)]
    pub velocity: [f64; 2],
    /// How it moves (default: constant velocity).
    #[serde(default = "default_model")]
    pub model: PedModel,
    /// Social model: visited in a loop (empty: stand still, yielding only when pushed).
    #[serde(default)]
    pub waypoints: Vec<[f64; 2]>,
    /// Social model: preferred walking speed (m/s).
    #[serde(default = "default_speed")]
    pub speed: f64,
    /// Body radius for collisions and social forces (m).
    #[serde(default = "default_radius")]
    pub radius: f64,
    /// Stands still until this time (s), then walks (e.g. out from behind a pillar).
    #[serde(default)]
    pub start_time: f64,
}

fn default_model() -> PedModel {
    PedModel::Constant
}
fn default_speed() -> f64 {
    1.0
}
fn default_radius() -> f64 {
    0.25
}

/// HPPS-like pose noise: σ grows linearly with the robot–trolley distance
/// from its `near` value at 0 m to its `far` value at `range` and beyond; the
/// error evolves slowly (AR(1) with coefficient `correlation` per planning
/// cycle), like a filtered estimate that is refined as the robot closes in.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionSpec {
    /// σ of x and y at 0 m (m).
    pub sigma_pos_near: f64,
    /// σ of x and y at `range` and beyond (m).
    pub sigma_pos_far: f64,
    /// σ of the yaw at 0 m (rad).
    pub sigma_theta_near: f64,
    /// σ of the yaw at `range` and beyond (rad).
    pub sigma_theta_far: f64,
    /// Distance at which σ reaches its `far` value (m).
    pub range: f64,
    /// AR(1) coefficient of the error per planning cycle, in [0, 1).
    pub correlation: f64,
}

impl Default for PerceptionSpec {
    fn default() -> Self {
        PerceptionSpec {
            sigma_pos_near: 0.02,
            sigma_pos_far: 0.15,
            sigma_theta_near: 0.02,
            sigma_theta_far: 0.10,
            range: 8.0,
            correlation: 0.9,
        }
    }
}

/// Per-seed randomisation so that 50 runs differ.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JitterSpec {
    /// Uniform ± offset on each pedestrian start coordinate (m).
    pub pedestrian_position: f64,
    /// Relative ± change of each pedestrian's speed.
    pub pedestrian_speed: f64,
    /// Uniform ± offset on the robot start coordinates (m).
    pub robot_position: f64,
}

impl Default for JitterSpec {
    fn default() -> Self {
        JitterSpec {
            pedestrian_position: 0.3,
            pedestrian_speed: 0.1,
            robot_position: 0.2,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotSpec {
    start: [f64; 3],
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrolleySpec {
    pose: [f64; 3],
    #[serde(default = "default_standoff")]
    standoff: f64,
}

fn default_standoff() -> f64 {
    0.55
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    map: PathBuf,
    #[serde(default = "default_time_limit")]
    time_limit: f64,
    /// Constant-velocity pedestrians leaving the map re-enter on the far side.
    #[serde(default = "default_true")]
    wrap: bool,
    robot: RobotSpec,
    trolley: TrolleySpec,
    #[serde(default)]
    perception: PerceptionSpec,
    #[serde(default)]
    jitter: JitterSpec,
    #[serde(default)]
    pedestrian: Vec<PedSpec>,
}

fn default_time_limit() -> f64 {
    120.0
}
fn default_true() -> bool {
    true
}

/// A loaded, validated scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Used in the table and as the PNG name.
    pub name: String,
    /// Free text; may be empty.
    pub description: String,
    /// The map's YAML, resolved against the scenario file's folder.
    pub map_path: PathBuf,
    /// The occupancy map, map frame in metres.
    pub map: OccupancyMap,
    /// Seconds; still driving then counts as timed out.
    pub time_limit: f64,
    /// Constant-velocity pedestrians leaving the map re-enter on the far side.
    pub wrap: bool,
    /// Robot start pose in the map frame (before jitter).
    pub robot_start: Pose2,
    /// True trolley pose: centre on the ground, yaw of its nose (map frame).
    pub trolley: Pose2,
    /// Handle edge to robot centre at the grasp pose (m).
    pub standoff: f64,
    /// Noise on the trolley pose the planner sees.
    pub perception: PerceptionSpec,
    /// Per-seed randomisation of the starts.
    pub jitter: JitterSpec,
    /// Pedestrians as written in the file (before jitter).
    pub pedestrians: Vec<PedSpec>,
}

impl Scenario {
    /// Loads a scenario TOML and the map it names (relative to the scenario file).
    pub fn load(path: &Path) -> Result<Self> {
        let text = read_text(path)?;
        let f: ScenarioFile =
            toml::from_str(&text).map_err(|e| Error::Parse { path: path.to_path_buf(), msg: e.to_string() })?;
        let map_path = path.parent().unwrap_or(Path::new(".")).join(&f.map);
        let map = OccupancyMap::load(&map_path)?;
        let s = Scenario {
            name: f.name,
            description: f.description,
            map_path,
            map,
            time_limit: f.time_limit,
            wrap: f.wrap,
            robot_start: Pose2::new(f.robot.start[0], f.robot.start[1], f.robot.start[2]),
            trolley: Pose2::new(f.trolley.pose[0], f.trolley.pose[1], f.trolley.pose[2]),
            standoff: f.trolley.standoff,
            perception: f.perception,
            jitter: f.jitter,
            pedestrians: f.pedestrian,
        };
        s.validate().map_err(|e| Error::Parse { path: path.to_path_buf(), msg: e.to_string() })?;
        Ok(s)
    }

    /// Checks numbers and that the start and trolley lie inside the map.
    pub fn validate(&self) -> Result<()> {
        let inside = |what: &str, x: f64, y: f64| -> Result<()> {
            if self.map.cell_of(x, y).is_none() {
                return Err(Error::invalid(what, format!("({x}, {y}) is outside the map {:?}", self.map.bounds())));
            }
            Ok(())
        };
        for (f, v) in [
            ("robot.start", [self.robot_start.x, self.robot_start.y, self.robot_start.theta]),
            ("trolley.pose", [self.trolley.x, self.trolley.y, self.trolley.theta]),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(Error::invalid(f, "must be three finite numbers [x, y, yaw]"));
            }
        }
        inside("robot.start", self.robot_start.x, self.robot_start.y)?;
        inside("trolley.pose", self.trolley.x, self.trolley.y)?;
        // The trolley body must stand in free space (a trolley inside a wall
        // would make the episode meaningless, not merely unreachable).
        let body = hpps::planner::trolley_obstacle(&self.trolley, &hpps::TrolleyModel::default());
        let [x0, y0, x1, y1] = self.map.bounds();
        let step = 0.5 * self.map.resolution;
        let r = body.half_length.hypot(body.half_width);
        let (nx, ny) = ((2.0 * r / step).ceil() as usize, (2.0 * r / step).ceil() as usize);
        for j in 0..=ny {
            for i in 0..=nx {
                let (x, y) = (self.trolley.x - r + i as f64 * step, self.trolley.y - r + j as f64 * step);
                if body.distance(x, y) <= 0.0
                    && x > x0
                    && y > y0
                    && x < x1
                    && y < y1
                    && self.map.cell(x, y) != hpps::planner::Cell::Free
                {
                    return Err(Error::invalid(
                        "trolley.pose",
                        format!(
                            "the trolley at ({}, {}) overlaps an obstacle of the map at ({x:.2}, {y:.2})",
                            self.trolley.x, self.trolley.y
                        ),
                    ));
                }
            }
        }
        if !(self.time_limit > 0.0 && self.time_limit.is_finite()) {
            return Err(Error::invalid(
                "time_limit",
                format!("must be a finite number of seconds > 0, got {}", self.time_limit),
            ));
        }
        if !(self.standoff >= 0.0 && self.standoff.is_finite()) {
            return Err(Error::invalid("trolley.standoff", "must be ≥ 0 m"));
        }
        let p = &self.perception;
        for (f, v) in [
            ("perception.sigma_pos_near", p.sigma_pos_near),
            ("perception.sigma_pos_far", p.sigma_pos_far),
            ("perception.sigma_theta_near", p.sigma_theta_near),
            ("perception.sigma_theta_far", p.sigma_theta_far),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(Error::invalid(f, "must be ≥ 0"));
            }
        }
        let range_ok = p.range.is_finite() && p.range > 0.0;
        if !range_ok || !(0.0..1.0).contains(&p.correlation) {
            return Err(Error::invalid("perception", "need range > 0 and 0 ≤ correlation < 1"));
        }
        for (i, ped) in self.pedestrians.iter().enumerate() {
            let all = ped.position.iter().chain(&ped.velocity).chain(ped.waypoints.iter().flatten());
            if all.into_iter().any(|v| !v.is_finite())
                || ped.radius.is_nan()
                || ped.radius <= 0.0
                || ped.speed.is_nan()
                || ped.speed < 0.0
                || !(ped.start_time >= 0.0 && ped.start_time.is_finite())
            {
                return Err(Error::invalid(
                    format!("pedestrian[{i}]"),
                    "positions, velocity and waypoints must be finite; radius > 0; speed ≥ 0; start_time ≥ 0",
                ));
            }
        }
        Ok(())
    }
}
