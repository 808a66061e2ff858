// Runs rollouts off the main thread so the page stays responsive; reports progress after
// every rollout. Messages in: {job, scenario, method, rollouts, seed, idm, brake};
// out: {job, model} (SMART loaded), {job, progress} … then {job, done, rollouts, scores} or
// {job, error}.
import init, * as wasm from "./pkg/stopgo_web.js";
import { ensureSmart } from "./smart.js";

const ready = init();

onmessage = async (ev) => {
  const m = ev.data;
  try {
    await ready;
    if (m.method === "smart") {
      const info = await ensureSmart(wasm);
      if (info) postMessage({ job: m.job, model: info });
    }
    const run = new wasm.SimRun(m.scenario, m.method, m.rollouts, BigInt(m.seed), m.idm ?? "", m.brake ?? "");
    const t0 = performance.now();
    while (run.advance()) postMessage({ job: m.job, progress: run.progress() });
    const ms = performance.now() - t0;
    postMessage({ job: m.job, done: true, ms, rollouts: run.rollouts(), scores: run.scores() });
  } catch (e) {
    postMessage({ job: m.job, error: String(e.message ?? e) });
  }
};
