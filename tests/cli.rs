//! The command line as a whole: every option of every command has a help text, and `--size`
//! is read by one parser, as WxH (width first), in every command that takes it.
use clap::CommandFactory;
use hpps_cli::cli::Cli;
use hpps_cli::cmd::{detect, parse_wxh};
use std::process::Command;

/// Every argument of `cmd` and its subcommands without a help text, as `path --name`.
fn missing_help(cmd: &clap::Command, path: &str, out: &mut Vec<String>) {
    for a in cmd.get_arguments() {
        let id = a.get_id().as_str();
        if id == "help" || id == "version" {
            continue;
        }
        let help = a.get_help().or(a.get_long_help()).map(|h| h.to_string()).unwrap_or_default();
        if help.trim().is_empty() {
            let name = a.get_long().map(|l| format!("--{l}")).unwrap_or_else(|| format!("<{id}>"));
            out.push(format!("{path} {name}"));
        }
    }
    for s in cmd.get_subcommands() {
        if s.get_about().is_none() && s.get_name() != "help" {
            out.push(format!("{path} {} (no about)", s.get_name()));
        }
        missing_help(s, &format!("{path} {}", s.get_name()), out);
    }
}

#[test]
fn every_option_of_every_command_has_a_help_text() {
    let cmd = Cli::command();
    cmd.clone().debug_assert();
    let mut missing = vec![];
    missing_help(&cmd, "hpps", &mut missing);
    assert!(missing.is_empty(), "options without a help text:\n{}", missing.join("\n"));
    // The walk sees the options it should (a flattened group included).
    let detect = cmd.find_subcommand("detect").expect("detect");
    for id in ["images", "detector", "labels", "classes", "size", "adapter"] {
        assert!(detect.get_arguments().any(|a| a.get_id() == id), "detect has no `{id}`");
    }
    assert!(cmd.get_subcommands().count() >= 14);
    // And it finds an option without one, however deep.
    let bare = clap::Command::new("x").subcommand(
        clap::Command::new("y").about("y").arg(clap::Arg::new("weights").long("weights")).arg(clap::Arg::new("file")),
    );
    let mut found = vec![];
    missing_help(&bare, "x", &mut found);
    assert_eq!(found, ["x y --weights", "x y <file>"]);
}

#[test]
fn size_is_width_by_height_everywhere() {
    assert_eq!(parse_wxh("--size", "640x480"), Ok((640, 480)));
    assert_eq!(parse_wxh("--size", "640X480"), Ok((640, 480)));
    assert_eq!(parse_wxh("--size", " 96 "), Ok((96, 96)));
    for bad in ["0", "64x0", "x64", "64x", "abc", "-32", "64x48x2", ""] {
        let e = parse_wxh("--size", bad).expect_err(bad);
        assert!(e.contains(&format!("--size `{bad}`")) && e.contains("WxH (width x height"), "{e}");
    }
    // detect reads it through the same parser, then asks for multiples of 32.
    assert_eq!(detect::parse_size("640x384").unwrap(), (640, 384));
    let e = detect::parse_size("64x").unwrap_err().to_string();
    assert!(e.contains("WxH (width x height"), "{e}");
    let e = detect::parse_size("640x200").unwrap_err().to_string();
    assert!(e.contains("multiples of 32"), "{e}");
    // bench too, before it opens an adapter.
    let out = Command::new(env!("CARGO_BIN_EXE_hpps")).args(["bench", "--size", "64x"]).output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && e.contains("--size `64x`") && e.contains("WxH (width x height"), "{e}");
    // And every help text says WxH.
    let cmd = Cli::command();
    for (sub, arg) in [("bench", "size"), ("detect", "size"), ("keypoints", "input_size")] {
        let s = cmd.find_subcommand(sub).unwrap();
        let a = s.get_arguments().find(|a| a.get_id() == arg).unwrap();
        let help = a.get_help().unwrap().to_string();
        assert!(help.contains("WxH (width x height)"), "{sub} --{arg}: {help}");
    }
}
