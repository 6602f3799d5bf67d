//! Closed-loop simulation of the trolley approach: scenario files, pedestrians
//! (constant velocity or social force), HPPS-like pose noise, the planner and
//! tracker in the loop, and the evaluation table and figure of `hpps sim-plan`.
pub mod approach_loop;
pub mod closed_loop;
pub mod pedestrians;
pub mod report;
pub mod scenario;
pub mod tracking;
pub mod view_score;

pub use closed_loop::{run_episode, Episode, Outcome, SimConfig};
pub use report::{render_runs, summarize, Summary};
pub use scenario::Scenario;
pub use tracking::{PedTracker, TrackingSpec};
