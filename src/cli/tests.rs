//! The CLI's unit tests: the registries' flags and choices, `compare` rows, every `gui`
//! flag reaching the app.

use super::*;
use clap::CommandFactory;

fn parse(args: &[&str]) -> Cli {
    let mut all = vec!["superdense"];
    all.extend_from_slice(args);
    Cli::try_parse_from(all).unwrap()
}

/// The test-only `probe` method (one file, one registry line) is a CLI choice with its
/// own flag, without a line of the CLI naming it.
#[test]
fn a_registered_method_is_a_cli_choice_with_its_flags() {
    let cmd = Cli::command();
    let run = cmd.find_subcommand("run").unwrap();
    let choices: Vec<String> = run
        .get_arguments()
        .find(|a| a.get_id() == "expansion")
        .unwrap()
        .get_possible_values()
        .iter()
        .map(|v| v.get_name().to_string())
        .collect();
    assert_eq!(
        choices,
        ["none", "nearest", "adhoc", "slic", "s3", "ipbasic", "fbs", "probe", "mine"]
    );
    let Some(Command::Run(a)) = parse(&[
        "run",
        "--expansion",
        "probe",
        "--probe-confidence",
        "0.75",
        "--out",
        "x",
    ])
    .command
    else {
        panic!("not run");
    };
    assert_eq!(a.expansion, crate::expand::probe::ID);
    let p: crate::expand::probe::ProbeParams = a
        .pipeline
        .expand
        .config
        .get(crate::expand::probe::ID)
        .unwrap();
    assert_eq!(p.confidence, 0.75);
    assert!(a.pipeline.expand.explicit);
    // A bad value is refused naming the flag.
    let e = anyhow::Error::from(crate::Error::param("probe_confidence", "must be in (0, 1]"));
    assert_eq!(message(&e), "--probe-confidence: must be in (0, 1]");
    assert_eq!(exit_code(&e), 2);
    let internal = anyhow::Error::from(crate::Error::internal("rerun", "gone"));
    assert_eq!(exit_code(&internal), 3);
}

/// `compare` runs every registered method: the probe has its row in the table.
#[test]
fn compare_has_a_row_for_every_registered_method() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("cmp");
    let Some(Command::Compare(a)) = parse(&[
        "compare",
        "--scale",
        "0.2",
        "--no-stereo",
        "--out",
        out.to_str().unwrap(),
    ])
    .command
    else {
        panic!("not compare");
    };
    compare(a).unwrap();
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    for id in crate::expand::all() {
        assert!(
            table.lines().any(|l| l.starts_with(&format!("| {id} |"))),
            "no row for {id}:\n{table}"
        );
    }
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("metrics.json")).unwrap()).unwrap();
    let probe = j["runs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["expansion"] == "probe")
        .unwrap();
    assert!(probe["metrics"]["all"]["avg"].as_f64().unwrap() > 0.0);
    assert_eq!(j["expand_params"]["methods"]["probe"]["confidence"], 0.5);
}

/// Every flag of `gui` reaches what the app starts with: for each argument, some value
/// makes the launch options differ from the defaults' (a flag dropped on the way never
/// does).
#[cfg(feature = "gui")]
#[test]
fn every_gui_flag_is_carried_into_the_app() {
    let gui_of = |args: &[&str]| -> Option<String> {
        let mut all = vec!["superdense", "gui"];
        all.extend_from_slice(args);
        let Ok(Cli {
            command: Some(Command::Gui(a)),
        }) = Cli::try_parse_from(all)
        else {
            return None;
        };
        let o = gui_launch_options(&a);
        Some(format!(
            "{:?}",
            (
                &o.load,
                &o.screenshot,
                &o.bench,
                o.colours,
                (o.columns, &o.column_methods),
                &o.figure,
                o.expansion,
                o.guidance,
                &o.expand,
                &o.dataset,
                o.inspect,
                o.confidence,
            )
        ))
    };
    let default = gui_of(&[]).unwrap();
    let cmd = Cli::command();
    let gui = cmd.find_subcommand("gui").unwrap();
    let candidates = [
        "3",
        "0.37",
        "7x5",
        "uniform:0.3",
        "x.png",
        "1-c",
        "0.9",
        "21",
        "97",
        "12,34",
    ];
    let mut checked = 0;
    for arg in gui.get_arguments() {
        let id = arg.get_id().as_str();
        if id == "help" || id == "version" {
            continue;
        }
        let flag = match (arg.get_long(), arg.is_positional()) {
            (Some(l), _) => Some(format!("--{l}")),
            (None, true) => None,
            (None, false) => continue,
        };
        let takes_value = arg.get_action().takes_values();
        let mut values: Vec<String> = arg
            .get_possible_values()
            .iter()
            .map(|v| v.get_name().to_string())
            .collect();
        values.extend(candidates.iter().map(|c| c.to_string()));
        let mut tries: Vec<Vec<String>> = Vec::new();
        if !takes_value && !arg.is_positional() {
            tries.push(vec![flag.clone().unwrap()]);
        } else {
            for v in &values {
                tries.push(match &flag {
                    Some(f) => vec![f.clone(), v.clone()],
                    None => vec![v.clone()],
                });
            }
        }
        // `--bench-out` needs `--bench-frames`.
        let extra: Vec<String> = if id == "bench_out" {
            vec!["--bench-frames".into(), "3".into()]
        } else {
            vec![]
        };
        let base = gui_of(&extra.iter().map(String::as_str).collect::<Vec<_>>());
        let carried = tries.iter().any(|t| {
            let mut args: Vec<&str> = extra.iter().map(String::as_str).collect();
            args.extend(t.iter().map(String::as_str));
            gui_of(&args).is_some_and(|o| Some(&o) != base.as_ref() && o != default)
        });
        assert!(carried, "gui {id} does not reach the app's launch options");
        checked += 1;
    }
    // The scene, expansion (every method's), evaluation, matcher, GSM and GDC flags.
    assert!(checked > 40, "only {checked} flags checked");
}

/// `gui --gdc-k 20`: the app's configuration carries the GDC settings (they were dropped
/// once).
#[cfg(feature = "gui")]
#[test]
fn gui_carries_the_gdc_settings() {
    let Some(Command::Gui(a)) = parse(&["gui", "--gdc-k", "20", "--guidance", "gdc"]).command
    else {
        panic!("not gui");
    };
    let o = gui_launch_options(&a);
    let gdc: GdcParams = o.load.config.guide.get(crate::guide::gdc::ID).unwrap();
    assert_eq!(gdc.k, 20);
    assert_eq!(o.guidance, Some(crate::guide::gdc::ID));
    assert!(o.expand.is_none(), "no expansion flag was given");
}

/// A read error's reason shows once (it was printed twice: the message and its source), and
/// context around a core error is kept.
#[test]
fn a_read_error_names_its_reason_once() {
    let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
    let e: anyhow::Error = crate::Error::read(std::path::Path::new("/x/y.png"), io).into();
    let m = message(&e);
    assert_eq!(m.matches("no such file").count(), 1, "{m}");
    assert!(m.contains("/x/y.png"), "{m}");
    let wrapped = e.context("frame 3");
    let m = message(&wrapped);
    assert!(m.contains("frame 3") && m.contains("no such file"), "{m}");
}

/// The app's *fit to this scene* trains with the CLI's self-supervised defaults (the
/// correctness term's weight included: `fit_bce`).
#[cfg(feature = "train")]
#[test]
fn the_apps_fit_uses_the_clis_self_supervised_defaults() {
    use crate::learn::train::{Init, TrainConfig, FIT_STEPS};
    let steps = FIT_STEPS.to_string();
    let Some(Command::Train(a)) = parse(&[
        "train",
        "--self-supervised",
        "scene",
        "--scenes",
        "0",
        "--steps",
        &steps,
        "--val-scenes",
        "0",
        "--out",
        "fit.onnx",
    ])
    .command
    else {
        panic!("not train");
    };
    let from_flags = super::train::config_of(&a, "c".into()).unwrap();
    let fit = TrainConfig {
        self_supervised: vec!["scene".into()],
        ..TrainConfig::fit("fit.onnx".into(), Init::Builtin, "c".into())
    };
    assert_eq!(from_flags, fit);
}
