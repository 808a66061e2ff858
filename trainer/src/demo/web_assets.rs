//! The browser's assets: sample scenarios, IDM parameters and the exported nano model.

use super::*;
use anyhow::Result;
use std::path::Path;
use stopgo_core::Scenario;
use stopgo_core::io;

pub(crate) fn write_web_samples(a: &Args, test: &[Scenario], idm_params: &Path) -> Result<()> {
    std::fs::create_dir_all(&a.web_assets)?;
    let n = test.len().min(16);
    io::write_scenarios(&a.web_assets.join("sample.tfrecord"), &test[..n])?;
    std::fs::copy(idm_params, a.web_assets.join("idm_params.json"))?;
    Ok(())
}

pub(crate) fn export_web(
    a: &Args,
    exp: &Experiment,
    test: &[Scenario],
    idm_params: &Path,
) -> Result<()> {
    write_web_samples(a, test, idm_params)?;
    // The browser model is always `nano`, trained with label smoothing.
    let ls = Loss::parse("ls").expect("ls is a loss");
    let nano = exp.model_dir(ls, "nano");
    if exp.plan.config != "nano" || !a.losses.contains(&ls) {
        train(exp, ls, "nano", &nano)?;
    }
    crate::export::export(&nano.join("model"), &a.web_assets.join("smart"), true, None)
}
