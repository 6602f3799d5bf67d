//! `hpps sim-approach`: the closed perception loop of the demo over seeds and the
//! three occlusion conditions, networks on the GPU runtime in the loop: docked
//! share, final error at the handle against the true grasp pose, collisions,
//! stalls, time and perception latency, as a table and `summary.json`.
use super::demo::{parse_condition, parse_latency, perceive, LookArgs};
use super::{CliResult, DeviceArgs};
use crate::perception::NetworkArgs;
use hpps_models::nms::NmsConfig;
use hpps_sim::eval::scene::Condition;
use hpps_sim::sim::approach_loop::{ApproachLoop, LoopConfig, LoopOutcome};
use hpps_sim::sim::report::quantile;
use hpps_sim::sim::view_score::by_range;
use hpps_sim::synth::progress::Progress;
use hpps_sim::synth::scene::SynthConfig;
use std::path::PathBuf;

/// `hpps sim-approach` options.
#[derive(clap::Args)]
pub struct Args {
    /// Seeds per condition.
    #[arg(long, default_value_t = 20)]
    pub runs: u64,
    /// First seed.
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Conditions to run (repeatable): no_occlusion, static_obstacles, occupied_trolley; default all three.
    #[arg(long)]
    pub condition: Vec<String>,
    /// Perception result delay in simulated time: `measured` or seconds.
    #[arg(long, default_value = "measured")]
    pub latency: String,
    /// The slow band of the approach.
    #[command(flatten)]
    pub look: LookArgs,
    /// The networks to load.
    #[command(flatten)]
    pub nets: NetworkArgs,
    /// Folder for summary.json (created; an existing summary.json is not replaced without --force).
    #[arg(long, default_value = "out/sim-approach")]
    pub out: PathBuf,
    /// Replace an existing summary.json.
    #[arg(long)]
    pub force: bool,
    /// Print the table as JSON on stdout instead.
    #[arg(long)]
    pub json: bool,
    /// No progress bar (there is none when stderr is not a terminal).
    #[arg(long)]
    pub quiet: bool,
    /// The adapter, precision and autotune options.
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Runs `hpps sim-approach`.
pub fn run(a: Args) -> CliResult {
    let latency = parse_latency(&a.latency)?;
    let mmaf = a.nets.mmaf()?;
    let conditions: Vec<Condition> = if a.condition.is_empty() {
        Condition::ALL.to_vec()
    } else {
        a.condition.iter().map(|s| parse_condition(s)).collect::<Result<_, _>>()?
    };
    a.look.validate()?;
    if a.runs == 0 || a.seed.checked_add(a.runs).is_none() {
        return Err("--runs must be at least 1 and --seed + --runs must fit in 64 bits".into());
    }
    let summary_path = a.out.join("summary.json");
    if summary_path.exists() && !a.force {
        return Err(format!("{}: exists; refusing to overwrite it (use --force)", summary_path.display()).into());
    }
    let gpu = a.device.open()?;
    let synth = SynthConfig::default();
    let mut perception = a.nets.load(&gpu, synth.setup, synth.model.clone(), NmsConfig::default())?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let total = conditions.len() * a.runs as usize;
    let mut progress = Progress::new("sim-approach", !a.quiet);
    let mut rows = vec![];
    let mut done = 0;
    let mut views = vec![];
    let mut episodes = vec![];
    for &c in &conditions {
        let mut eps = vec![];
        for seed in a.seed..a.seed + a.runs {
            let cfg = LoopConfig {
                latency,
                condition: c,
                mmaf,
                look_range: a.look.look_range,
                look_speed: a.look.look_speed,
                ..LoopConfig::default()
            };
            let mut lp = ApproachLoop::new(&synth, cfg, seed)?;
            lp.run(|r| perceive(&mut perception, r).map(|x| x.0), |_, _| Ok::<(), Box<dyn std::error::Error>>(()))?;
            let (ep, eh) = lp.final_error();
            let lat = lp.latencies_ms.iter().sum::<f64>() / lp.latencies_ms.len().max(1) as f64;
            eps.push((lp.outcome, ep, eh.to_degrees(), lp.t, lp.path_length, lat, lp.filter.held_close()));
            views.extend_from_slice(&lp.views);
            let est = lp.estimate_grasp_error();
            episodes.push(serde_json::json!({
                "condition": c.slug(), "seed": seed, "outcome": lp.outcome.name(),
                "final_pos_err_m": ep, "final_yaw_err_deg": eh.to_degrees(),
                "estimate_grasp_err_m": est.map(|e| e.0), "estimate_grasp_err_deg": est.map(|e| e.1.to_degrees()),
                "time_s": lp.t, "path_m": lp.path_length,
            }));
            done += 1;
            progress.update(done, total);
        }
        let n = eps.len() as f64;
        let count = |o: LoopOutcome| eps.iter().filter(|e| e.0 == o).count();
        let docked: Vec<_> = eps.iter().filter(|e| e.0 == LoopOutcome::Docked).collect();
        let pe: Vec<f64> = eps.iter().map(|e| e.1).collect();
        let he: Vec<f64> = eps.iter().map(|e| e.2).collect();
        rows.push(serde_json::json!({
            "condition": c.slug(), "runs": eps.len(),
            "docked": count(LoopOutcome::Docked), "docked_pct": 100.0 * count(LoopOutcome::Docked) as f64 / n,
            "missed": count(LoopOutcome::Missed), "collisions": count(LoopOutcome::Collision),
            "hit_standing": count(LoopOutcome::HitStanding), "timeouts": count(LoopOutcome::TimedOut),
            "unreachable": count(LoopOutcome::Unreachable),
            "final_pos_err_median_m": quantile(&pe, 0.5), "final_pos_err_p90_m": quantile(&pe, 0.9),
            "final_yaw_err_median_deg": quantile(&he, 0.5), "final_yaw_err_p90_deg": quantile(&he, 0.9),
            "mean_time_docked_s": docked.iter().map(|e| e.3).sum::<f64>() / docked.len().max(1) as f64,
            "mean_path_m": eps.iter().map(|e| e.4).sum::<f64>() / n,
            "perception_latency_ms_mean": eps.iter().map(|e| e.5).sum::<f64>() / n,
            "held_close": eps.iter().map(|e| e.6).sum::<usize>(),
            "seeds": [a.seed, a.seed + a.runs - 1],
        }));
    }
    let bands = by_range(&views);
    let json = serde_json::json!({
        "adapter": gpu.summary.name, "latency": a.latency, "min_range_m": a.nets.min_range, "rows": rows,
        "views_by_range": bands, "episodes": episodes,
    });
    std::fs::write(&summary_path, serde_json::to_string_pretty(&json)?)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
        return Ok(());
    }
    println!(
        "{:<18} {:>5} {:>7} {:>6} {:>6} {:>7} {:>8} {:>16} {:>16} {:>9} {:>10}",
        "condition",
        "runs",
        "docked",
        "missed",
        "coll.",
        "hit st.",
        "timeout",
        "pos err med/p90",
        "yaw err med/p90",
        "latency",
        "held close"
    );
    for r in &rows {
        println!(
            "{:<18} {:>5} {:>6.0}% {:>6} {:>6} {:>7} {:>8} {:>7.3}/{:.3} m {:>7.1}/{:.1} deg {:>6.0} ms {:>10}",
            r["condition"].as_str().unwrap_or(""),
            r["runs"],
            r["docked_pct"].as_f64().unwrap_or(0.0),
            r["missed"],
            r["collisions"],
            r["hit_standing"],
            r["timeouts"],
            r["final_pos_err_median_m"].as_f64().unwrap_or(f64::NAN),
            r["final_pos_err_p90_m"].as_f64().unwrap_or(f64::NAN),
            r["final_yaw_err_median_deg"].as_f64().unwrap_or(f64::NAN),
            r["final_yaw_err_p90_deg"].as_f64().unwrap_or(f64::NAN),
            r["perception_latency_ms_mean"].as_f64().unwrap_or(f64::NAN),
            r["held_close"],
        );
    }
    println!("\nevery view of the target against the truth at capture, all conditions (before the filter):");
    println!("{:<12} {:>6} {:>8} {:>13} {:>10} {:>8}", "range", "views", "located", "centre err", "yaw err", "flipped");
    for b in &bands {
        let band = if b.to_m.is_finite() {
            format!("{:.1}-{:.1} m", b.from_m, b.to_m)
        } else {
            format!(">= {:.1} m", b.from_m)
        };
        println!(
            "{band:<12} {:>6} {:>7.0}% {:>11.3} m {:>6.1} deg {:>7.0}%",
            b.views,
            100.0 * b.located,
            b.centre_median_m,
            b.yaw_median_deg,
            100.0 * b.flipped
        );
    }
    println!("(medians of the located views; located: an idle trolley within 1 m of the target; flipped: yaw off by > 90 deg)");
    println!("wrote {} ({} on {})", summary_path.display(), a.latency, gpu.summary.name);
    Ok(())
}
