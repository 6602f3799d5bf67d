//! `hpps sim-plan`: closed-loop benchmark of Multi-Risk-RRT against the plain
//! Risk-RRT baseline on scenario files, same seeds for both, with a table of
//! success, collisions (moving, and hit while standing), stalls (timeouts),
//! other failures (unreachable, missed), execution time, path length and
//! planning time per cycle, and a PNG of one run's trajectories per scenario.
//! Pedestrians reach the planner through a noisy tracker unless `--perfect-tracking`.
use super::CliResult;
use hpps::output::OutputPlan;
use hpps::planner::PlannerKind;
use hpps_sim::sim::{render_runs, run_episode, summarize, Episode, Outcome, Scenario, SimConfig, Summary};
use hpps_sim::synth::progress::Progress;
use std::path::PathBuf;

/// `hpps sim-plan` options.
#[derive(clap::Args)]
pub struct Args {
    /// Scenario TOML file(s) (see scenarios/README.md); repeat the flag for several.
    #[arg(long, required = true)]
    pub scenario: Vec<PathBuf>,
    /// Seeds per scenario and planner.
    #[arg(long, default_value_t = 50)]
    pub runs: u64,
    /// First seed; runs use seeds first..first+runs.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which planners to run: both, multi-risk-rrt or risk-rrt.
    #[arg(long, default_value = "both")]
    pub planner: String,
    /// Tree extensions per planning cycle (overrides the default).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Folder for the PNGs and summary.json (created; files in it are not replaced without --force).
    #[arg(long, default_value = "out/sim-plan")]
    pub out: PathBuf,
    /// Replace existing output files.
    #[arg(long)]
    pub force: bool,
    /// Print one line per episode.
    #[arg(long)]
    pub verbose: bool,
    /// Give the planner every pedestrian's true position and velocity instead
    /// of the noisy, delayed, occluded tracker.
    #[arg(long)]
    pub perfect_tracking: bool,
    /// Ablation: drive without the navigator's control-rate guard (the planner alone
    /// keeps the robot off pedestrians).
    #[arg(long)]
    pub no_guard: bool,
    /// No progress bar (there is none when stderr is not a terminal).
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `hpps sim-plan`.
pub fn run(args: Args) -> CliResult {
    let kinds: Vec<PlannerKind> = match args.planner.as_str() {
        "both" => vec![PlannerKind::MultiRiskRrt, PlannerKind::RiskRrt],
        "multi-risk-rrt" => vec![PlannerKind::MultiRiskRrt],
        "risk-rrt" => vec![PlannerKind::RiskRrt],
        other => {
            return Err(format!("--planner: unknown planner `{other}` (use both, multi-risk-rrt or risk-rrt)").into())
        }
    };
    if args.runs == 0 || args.seed.checked_add(args.runs).is_none() {
        return Err("--runs must be at least 1 and --seed + --runs must fit in 64 bits".into());
    }
    let scenarios: Vec<Scenario> = args.scenario.iter().map(|p| Scenario::load(p)).collect::<Result<_, _>>()?;
    let summary_path = args.out.join("summary.json");
    if args.out.exists() && !args.out.is_dir() {
        return Err(format!("{}: --out exists and is not a folder", args.out.display()).into());
    }
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    // Every output is checked before the runs: none exists (unless --force), none is a folder,
    // none is a scenario file, no two are the same.
    let mut plan = OutputPlan::new(args.force);
    for p in &args.scenario {
        plan = plan.input("--scenario", p);
    }
    plan = plan.output("summary.json", &summary_path)?;
    for s in &scenarios {
        plan = plan.output(&format!("the plot of scenario `{}`", s.name), &args.out.join(format!("{}.png", s.name)))?;
    }
    let mut cfg = SimConfig::default();
    if let Some(n) = args.iterations {
        if n == 0 {
            return Err("--iterations must be at least 1 (tree expansions per planning cycle)".into());
        }
        cfg.planner.iterations = n;
    }
    if args.perfect_tracking {
        cfg.tracking = None;
    }
    cfg.planner.guard = !args.no_guard;
    let total = scenarios.len() * kinds.len() * args.runs as usize;
    let mut progress = Progress::new("sim-plan", !args.quiet && !args.verbose);
    let mut done = 0;
    cfg.planner.validate()?;
    let half = (0.5 * cfg.trolley.body.length, 0.5 * cfg.trolley.body.width);
    let mut rows: Vec<(String, PlannerKind, Summary)> = vec![];
    let mut all: Vec<(String, PlannerKind, Vec<Episode>)> = vec![];
    for scn in &scenarios {
        let mut firsts: Vec<(&'static str, Episode)> = vec![];
        for &kind in &kinds {
            let mut eps = Vec::with_capacity(args.runs as usize);
            for seed in args.seed..args.seed + args.runs {
                let mut c = cfg.clone();
                c.record = seed == args.seed;
                let ep = run_episode(scn, kind, seed, &c)?;
                if args.verbose {
                    // Where it stopped, for the outcomes that end standing at or short of the goal.
                    let off = match ep.outcome {
                        Outcome::Success | Outcome::Missed | Outcome::TimedOut => format!(
                            ", {:.2} m / {:.1}° off the true grasp pose",
                            ep.final_error.0,
                            ep.final_error.1.to_degrees()
                        ),
                        _ => String::new(),
                    };
                    eprintln!(
                        "{} {} seed {seed}: {} in {:.1} s{off}, {:.1} m, {} cycles, median {:.1} ms, {} guard stops",
                        scn.name,
                        kind.name(),
                        ep.outcome.name(),
                        ep.exec_time,
                        ep.path_length,
                        ep.cycle_ms.len(),
                        hpps_sim::sim::report::quantile(&ep.cycle_ms, 0.5),
                        ep.guard_stops
                    );
                }
                eps.push(ep);
                done += 1;
                progress.update(done, total);
            }
            firsts.push((kind.name(), eps[0].clone()));
            let s = summarize(&eps);
            rows.push((scn.name.clone(), kind, s));
            for e in eps.iter_mut() {
                e.robot_path.clear();
                e.ped_paths.clear();
            }
            all.push((scn.name.clone(), kind, eps));
        }
        let refs: Vec<(&str, &Episode)> = firsts.iter().map(|(n, e)| (*n, e)).collect();
        render_runs(scn, &refs, half, &args.out.join(format!("{}.png", scn.name)), true)?;
    }
    println!("{}", Summary::header());
    for (name, kind, s) in &rows {
        println!("{}", s.row(name, kind.name()));
    }
    for &kind in &kinds {
        let eps: Vec<Episode> =
            all.iter().filter(|(_, k, _)| *k == kind).flat_map(|(_, _, e)| e.iter().cloned()).collect();
        println!("{}", summarize(&eps).row("ALL", kind.name()));
    }
    let json: Vec<serde_json::Value> = rows
        .iter()
        .map(|(n, k, s)| {
            serde_json::json!({
                "scenario": n, "planner": k.name(), "runs": s.runs, "successes": s.successes,
                "collisions": s.collisions, "hit_standing": s.hit_standing, "timeouts": s.timeouts, "other_failures": s.other_failures,
                "mean_exec_time_s": s.mean_exec_time, "mean_path_length_m": s.mean_path_length,
                "cycle_median_ms": s.cycle_median_ms, "cycle_p95_ms": s.cycle_p95_ms, "cycle_max_ms": s.cycle_max_ms,
            })
        })
        .collect();
    let json = serde_json::json!({
        "tracking": cfg.tracking, "seeds": [args.seed, args.seed + args.runs - 1], "rows": json,
    });
    hpps::output::write_bytes(&summary_path, serde_json::to_string_pretty(&json)?.as_bytes(), args.force)?;
    println!("wrote {} and one PNG per scenario in {}", summary_path.display(), args.out.display());
    Ok(())
}
