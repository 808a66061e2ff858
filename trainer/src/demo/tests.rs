use super::*;
use stopgo_core::{Scenario, io};

#[test]
fn unobserved_evaluated_objects_are_left_out() {
    use stopgo_core::scenario::{Difficulty, RequiredPrediction};
    let mut s = stopgo_core::tokenizer::synthetic::freeway_scenario(1, 3, (20.0, 25.0));
    s.sdc_track_index = Some(0);
    s.tracks_to_predict = [1, 2]
        .map(|i| RequiredPrediction {
            track_index: i,
            difficulty: Difficulty::None,
        })
        .to_vec();
    s.tracks[1].states[s.current_index].valid = false;
    let mut lost = s.clone();
    for t in &mut lost.tracks {
        t.states[lost.current_index].valid = false;
    }
    let (kept, dropped) = evaluable_in_observation(vec![s, lost]);
    assert_eq!((kept.len(), dropped), (1, 4));
    assert_eq!(kept[0].sdc_track_index, Some(0));
    let left: Vec<usize> = kept[0]
        .tracks_to_predict
        .iter()
        .map(|r| r.track_index)
        .collect();
    assert_eq!(left, [2]);
}

/// `--pretrained DIR` takes each loss's exported model from DIR/<loss>, skips a missing loss,
/// refuses a folder whose model has another loss, and names the export command when DIR
/// holds none; DIR/reactive adds the reactive fine-tune when it is there.
#[test]
fn pretrained_models_are_found_per_loss() {
    use stopgo_model::config::SmartConfig;
    use stopgo_model::train::{TrainConfig, Trainer};
    let dir = std::env::temp_dir().join(format!("stopgo-pretrained-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let all = [Loss::Ce, Loss::parse("ls").unwrap()];
    let err = pretrained_models(&dir, &all).unwrap_err().to_string();
    assert!(
        err.contains("holds no model") && err.contains("stopgo export"),
        "{err}"
    );

    let sc = [stopgo_core::tokenizer::synthetic::freeway_scenario(
        1,
        2,
        (20.0, 25.0),
    )];
    let vocab = stopgo_core::tokenizer::MotionVocab::build(
        &sc,
        &stopgo_core::tokenizer::VocabConfig {
            size: 16,
            ..Default::default()
        },
    )
    .unwrap();
    let mut cfg = SmartConfig::nano();
    cfg.vocab_size = vocab.len();
    let device = stopgo_model::backend::default_device().unwrap();
    let save = |loss: Loss, folder: &str| {
        let tc = TrainConfig {
            loss,
            ..TrainConfig::default()
        };
        let t = Trainer::new(cfg.clone(), tc, vocab.clone(), Default::default(), &device);
        t.bundle().save(&dir.join(folder), true).unwrap();
    };
    save(Loss::parse("ls").unwrap(), "ls");
    let found = pretrained_models(&dir, &all).unwrap();
    assert_eq!(found.len(), 1, "only ls is shipped");
    assert_eq!((found[0].0, found[0].1.clone()), (all[1], dir.join("ls")));
    assert_eq!(
        pretrained_reactive(&dir).unwrap(),
        None,
        "no reactive fine-tune yet"
    );
    save(Loss::Ce, REACTIVE.0);
    assert_eq!(
        pretrained_reactive(&dir).unwrap(),
        Some(dir.join("reactive"))
    );
    std::fs::write(dir.join("reactive/config.json"), "{").unwrap();
    let err = pretrained_reactive(&dir).unwrap_err().to_string();
    assert!(err.contains("config.json"), "{err}");
    save(Loss::parse("sce").unwrap(), "ce");
    let err = pretrained_models(&dir, &all).unwrap_err().to_string();
    assert!(err.contains("\"sce\", not ce"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The what-if stage runs `stopgo whatif`'s defaults (with the demo's seed) unless
/// `--whatif-scenarios` says otherwise, and 0 skips it.
#[test]
fn the_whatif_stage_takes_the_benchmark_defaults_and_the_demo_seed() {
    use stopgo_core::whatif::WhatifConfig;
    let parse = |words: &[&str]| {
        let crate::Command::Demo(a) = crate::parse_words(words) else {
            panic!("not demo");
        };
        a
    };
    let a = parse(&["demo", "--seed", "3"]);
    assert_eq!(a.whatif_scenarios, WhatifConfig::default().scenarios);
    assert_eq!(
        whatif_config(a.whatif_scenarios, a.seed),
        WhatifConfig {
            seed: 3,
            ..WhatifConfig::default()
        }
    );
    let off = parse(&["demo", "--whatif-scenarios", "0"]);
    assert_eq!(off.whatif_scenarios, 0);
    assert!(whatif_section(&off, None).contains("Skipped (`--whatif-scenarios 0`)"));
    assert!(whatif_section(&a, None).contains("no scenario of the clean test split has a leader"));
}

/// The stage reads only the test shards, labels the rows as Table 2 does, writes the three
/// files, and the report section embeds the table.
#[test]
fn the_whatif_stage_writes_the_table_and_plot_with_table2_labels() {
    use stopgo_core::tokenizer::synthetic::freeway_scenario;
    let dir = std::env::temp_dir().join(format!("stopgo-demo-whatif-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scenes = |first: u64, n: usize| -> Vec<Scenario> {
        (0..n)
            .map(|i| {
                let mut s = freeway_scenario(first + i as u64, 40, (18.0, 30.0));
                s.id = format!("s{first}-{i}");
                s
            })
            .collect()
    };
    io::write_scenarios(&dir.join("test.tfrecord-00000-of-00001"), &scenes(100, 4)).unwrap();
    io::write_scenarios(&dir.join("train.tfrecord-00000-of-00001"), &scenes(200, 2)).unwrap();
    let methods = [
        ("IDM".to_string(), "idm".to_string()),
        ("constant speed".to_string(), "cv".to_string()),
    ];
    let mut cfg = whatif_config(2, 5);
    cfg.rollouts = 2;
    let out = dir.join("out");
    let report = whatif_stage(&dir, &methods, &cfg, &out, true)
        .unwrap()
        .expect("the freeway scenes have leaders");
    assert_eq!(report.scanned, 4, "the test shard only");
    assert_eq!(report.scenes.len(), 2);
    let names: Vec<&str> = report.methods.iter().map(|m| m.method.as_str()).collect();
    assert_eq!(names, ["IDM", "constant speed"]);
    let md = std::fs::read_to_string(out.join("whatif.md")).unwrap();
    assert_eq!(md, report.to_markdown());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("whatif.json")).unwrap()).unwrap();
    assert_eq!(json["methods"][0]["method"], "IDM");
    assert_eq!(
        &std::fs::read(out.join("whatif.png")).unwrap()[1..4],
        b"PNG"
    );
    // IDM stops its first follower every time, constant speed never does
    let idm = first_follower_line(&report.methods[0]);
    assert!(
        idm.starts_with("IDM: first-follower collision rate 0.00"),
        "{idm}"
    );
    assert!(idm.contains("stop share 1.00"), "{idm}");
    let cv = first_follower_line(&report.methods[1]);
    assert!(cv.ends_with("stop share 0.00 [0.00, 0.00]"), "{cv}");
    let crate::Command::Demo(a) = crate::parse_words(&["demo"]) else {
        panic!("not demo");
    };
    let section = whatif_section(&a, Some(&report));
    assert!(section.contains("[whatif.md](whatif.md)") && section.contains("(whatif.png)"));
    assert!(section.contains(&md), "{section}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The headline holds each SMART row's realism on every target and its paired difference
/// from IDM and constant speed, with an interval, as the scores give them.
#[test]
fn the_headline_gives_paired_differences_from_both_baselines_per_target() {
    use crate::scoring::{paired, read_limited, score_policy};
    let Some(json) = stopgo_tests::fixture("i24/REC_i_RT_LINEAR_ST30.json") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("stopgo-headline-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let json = json.display().to_string();
    let crate::Command::Demo(a) = crate::parse_words(&["demo", "--real-test", &json]) else {
        panic!("not demo");
    };
    let files = prepare_real_test(&a, &dir).unwrap();
    let scenes = read_limited(&files, Some(6)).unwrap();
    assert!(scenes.len() >= 3, "{} real scenarios", scenes.len());
    let n = scenes.len();
    // log replay stands in for a SMART model: the realism ceiling, so its gap is positive
    let rows: Vec<MethodScores> = [
        ("SMART (stand-in)", "log"),
        ("IDM", "idm"),
        ("constant speed", "cv"),
    ]
    .iter()
    .map(|(label, spec)| {
        let p = crate::rollout::policy_from_spec(spec).unwrap();
        score_policy(p.as_ref(), label, &scenes, (2, 3), true, |_| Ok(()))
            .unwrap()
            .0
    })
    .collect();
    assert_eq!(rows[0].per_scenario.len(), n);
    let text = headline(&[("clean", &rows), ("real_i24", &rows[..2])], None, 3);
    let realism = |m: &MethodScores| m.challenge_2025.bucketed_metrics.realism_meta_metric;
    let d_idm = realism(&rows[0]) - realism(&rows[1]);
    let d_cv = realism(&rows[0]) - realism(&rows[2]);
    assert!(
        d_idm > 0.0 && d_cv > 0.0,
        "log replay above both: {d_idm} {d_cv}"
    );
    let iv = paired(&rows[0].per_scenario, &rows[1].per_scenario, 3).unwrap();
    assert!(text.contains("  SMART (stand-in)\n"), "{text}");
    let clean = text
        .lines()
        .find(|l| l.contains("clean test:"))
        .expect(&text);
    assert!(
        clean.contains(&format!("{:.4} (6 scenarios)", realism(&rows[0]))),
        "{clean}"
    );
    assert!(
        clean.contains(&format!("− IDM {d_idm:+.4} [{:+.4}, {:+.4}]", iv.lo, iv.hi)),
        "{clean}"
    );
    assert!(
        clean.contains(&format!("− constant speed {d_cv:+.4} [")),
        "{clean}"
    );
    // a target without a constant-speed row shows the IDM difference alone
    let real = text
        .lines()
        .find(|l| l.contains("real I-24:"))
        .expect(&text);
    assert!(
        real.contains("− IDM") && !real.contains("constant speed"),
        "{real}"
    );
    assert!(
        !text.contains("What-if"),
        "no what-if run, no what-if lines"
    );
    let none = headline(&[("clean", &rows[1..])], None, 3);
    assert!(none.contains("no SMART model in this run"), "{none}");
    std::fs::remove_dir_all(&dir).ok();
}
