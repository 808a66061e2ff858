//! The demo's stages between the data and the table: the test sets, their driving statistics,
//! the SMART models, the rows of the table and their scores, the browser assets.

use super::*;
use stopgo_core::data::SplitFiles;

/// A method of the table: `(label, policy spec)`.
pub(super) type Method = (String, String);

/// The scored test sets: the clean test split's sample, its observation (when the data has
/// one) and, separately, the real data of `--real-test`.
pub(super) fn test_targets(
    a: &Args,
    plan: &Plan,
    splits: &SplitFiles,
    data_dir: &Path,
    stages: &mut Stages,
) -> Result<(Vec<Target>, Option<Target>)> {
    let eval_scenarios = plan.eval_scenarios;
    let test = sample_scenarios(&splits.test, eval_scenarios, a.seed)?;
    if test.is_empty() {
        bail!("the test split of {} has no scenarios", data_dir.display());
    }
    let mut targets = vec![Target {
        key: "clean",
        title: format!(
            "clean test split (truth): {} of {} scenarios",
            test.len(),
            count_scenarios(&splits.test)?
        ),
        scenarios: test,
    }];
    let observed_files = observed_test_files(data_dir)?;
    if !observed_files.is_empty() {
        let sample = sample_scenarios(&observed_files, eval_scenarios, a.seed)?;
        let (observed, dropped) = evaluable_in_observation(sample);
        if observed.is_empty() {
            bail!("no observed test scenario has an evaluated object observed at its current step");
        }
        let left_out = if dropped > 0 {
            format!("; {dropped} evaluated objects unobserved at the current step left out")
        } else {
            String::new()
        };
        targets.push(Target {
            key: "observed",
            title: format!(
                "observed test split (ψ {} applied to the test blocks; the paper's setting): {} of {} scenarios{left_out}",
                a.noise,
                observed.len(),
                count_scenarios(&observed_files)?,
            ),
            scenarios: observed,
        });
    }
    if a.real_test.is_empty() {
        return Ok((targets, None));
    }
    let files = stages.time("real test data", || prepare_real_test(a, &a.out))?;
    // Real data is scarce: every scenario is scored, whatever the budget.
    let scenarios = read_limited(&files, None)?;
    if scenarios.is_empty() {
        bail!("--real-test holds no scenarios");
    }
    let real = Target {
        key: "real_i24",
        title: format!(
            "real I-24 data (--real-test, imported): {} of {} scenarios",
            scenarios.len(),
            count_scenarios(&files)?
        ),
        scenarios,
    };
    Ok((targets, Some(real)))
}

/// Driving and noise statistics (`driving_stats.md`, `driving_stats/`): real data (if given)
/// beside the training split, the truth and its observation.
pub(super) fn driving_statistics(
    a: &Args,
    splits: &SplitFiles,
    targets: &[Target],
    real: Option<&Target>,
) -> Result<()> {
    let lane = 3.66;
    let mut cols = Vec::new();
    if let Some(r) = real {
        cols.push(crate::data_compare::column("real I-24", &r.scenarios, lane));
    }
    let train = read_limited(splits.training(), Some(400))?;
    cols.push(crate::data_compare::column(
        "train (as trained on)",
        &train,
        lane,
    ));
    for t in targets {
        cols.push(crate::data_compare::column(
            &format!("test, {}", t.key),
            &t.scenarios,
            lane,
        ));
    }
    let dir = a.out.join("driving_stats");
    std::fs::create_dir_all(&dir)?;
    crate::data_compare::histograms(&cols, &dir)?;
    std::fs::write(
        a.out.join("driving_stats.md"),
        crate::data_compare::markdown(&cols),
    )?;
    Ok(())
}

/// The SMART rows `(label, policy spec)`, shipped (`--pretrained`) or trained here (reused when
/// trained on the same data and plan), and the vocabulary of the first one.
pub(super) fn smart_models(
    a: &Args,
    exp: &Experiment,
    same_data: bool,
    stages: &mut Stages,
) -> Result<(Vec<Method>, Option<PathBuf>)> {
    let plan = &exp.plan;
    let mut methods = vec![];
    let mut vocab: Option<PathBuf> = None;
    if let Some(shipped) = &a.pretrained {
        if !a.data.is_empty() || a.seed != 7 || plan.synth_hours != 1.0 || a.noise != "i24-like" {
            eprintln!(
                "warning: the models in {} were trained on the built-in data of --budget 1 \
                 --seed 7 --noise i24-like; this run's test split comes from other data",
                shipped.display()
            );
        }
        for (loss, dir) in pretrained_models(shipped, &a.losses)? {
            methods.push((smart_label(loss), format!("smart:{}", dir.display())));
            vocab.get_or_insert(dir.join("vocab.json"));
        }
        if let Some(dir) = pretrained_reactive(shipped)? {
            methods.push((REACTIVE.1.to_string(), format!("smart:{}", dir.display())));
        }
        return Ok((methods, vocab));
    }
    if a.baselines_only {
        return Ok((methods, vocab));
    }
    let mut to_train = Vec::new();
    for &loss in &a.losses {
        let dir = exp.model_dir(loss, &plan.config);
        if same_data && trained_already(&dir, loss, plan) {
            eprintln!(
                "== train SMART ({}): reusing {}",
                loss.name(),
                dir.display()
            );
        } else {
            to_train.push((loss, dir));
        }
    }
    let jobs = a.train_jobs as usize;
    if jobs == 1 {
        for (loss, dir) in &to_train {
            stages.time(&format!("train SMART ({})", loss.name()), || {
                train(exp, *loss, &plan.config, dir)
            })?;
        }
    } else {
        for group in to_train.chunks(jobs) {
            let names: Vec<&str> = group.iter().map(|(l, _)| l.name()).collect();
            let name = format!("train SMART ({}), one process each", names.join(", "));
            stages.time(&name, || train_in_processes(exp, &plan.config, group))?;
        }
    }
    for &loss in &a.losses {
        let dir = exp.model_dir(loss, &plan.config);
        methods.push((
            smart_label(loss),
            format!("smart:{}", dir.join("model").display()),
        ));
        vocab.get_or_insert(dir.join("model").join("vocab.json"));
    }
    Ok((methods, vocab))
}

/// The methods `(label, policy spec)` of the table and of the what-if benchmark.
pub(super) struct MethodRows {
    /// Reference rows (log replay, log via vocabulary), constant speed, IDM, the trigram and
    /// every SMART model.
    pub table: Vec<Method>,
    /// IDM, constant speed and every SMART model.
    pub whatif: Vec<Method>,
}

impl MethodRows {
    pub(super) fn new(
        idm_params: &Path,
        vocab_file: &Path,
        ngram_file: &Path,
        smart: Vec<Method>,
    ) -> Self {
        let constant_speed: Method = ("constant speed".into(), "cv".into());
        let idm: Method = ("IDM".into(), format!("idm:{}", idm_params.display()));
        let whatif = [idm.clone(), constant_speed.clone()]
            .into_iter()
            .chain(smart.iter().cloned())
            .collect();
        let mut table = vec![
            (LOG_REPLAY.into(), "log".into()),
            (
                LOG_VIA_VOCAB.into(),
                format!("log-via-vocab:{}", vocab_file.display()),
            ),
            constant_speed,
            idm,
            (TRIGRAM.into(), format!("ngram:{}", ngram_file.display())),
        ];
        table.extend(smart);
        Self { table, whatif }
    }
}

/// Rollouts and WOSAC scores of every method on every target (submissions in
/// `out/submissions[/<key>]`), one row list per target.
pub(super) fn score_targets(
    exp: &Experiment,
    methods: &[Method],
    targets: &[&Target],
    out: &Path,
    stages: &mut Stages,
) -> Result<Vec<Vec<MethodScores>>> {
    let mut scores = Vec::new();
    for t in targets {
        let sub_dir = if t.key == "clean" {
            out.join("submissions")
        } else {
            out.join("submissions").join(t.key)
        };
        std::fs::create_dir_all(&sub_dir)?;
        let mut rows = Vec::new();
        for (label, spec) in methods {
            let s = stages.time(&format!("rollouts + WOSAC ({label}, {})", t.key), || {
                evaluate(exp, label, spec, &t.scenarios, &sub_dir)
            })?;
            rows.push(s);
        }
        scores.push(rows);
    }
    Ok(scores)
}

/// The page's sample scenarios and IDM parameters, with the nano model exported when this run
/// trained one (a `--pretrained` run leaves the page's model as it is).
pub(super) fn web_assets_stage(
    a: &Args,
    exp: &Experiment,
    test: &[Scenario],
    idm_params: &Path,
    stages: &mut Stages,
) -> Result<()> {
    if let Some(shipped) = &a.pretrained {
        stages.time("web assets", || write_web_samples(a, test, idm_params))?;
        eprintln!(
            "   the page keeps its model ({}); {} is not copied into it",
            a.web_assets.join("smart").display(),
            shipped.display()
        );
    } else if !a.baselines_only {
        stages.time("export nano + web assets", || {
            export_web(a, exp, test, idm_params)
        })?;
    } else {
        stages.time("web assets", || write_web_samples(a, test, idm_params))?;
    }
    Ok(())
}
