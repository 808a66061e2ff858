// One worker of the page's pool (one per core, each with its own wasm instance and SMART
// model). Messages in:
//   {job, setup: {scenario, method, rollouts, seed, argument, brake, horizon}}  prepare a batch
//     (argument: IDM parameters for idm, sampling settings for smart)
//   {job, k, n}                                         run rollouts k..k+n of it (one batch)
//   {job, score: {scenario, rollouts, method}}                            WOSAC scores
//   {job, testHookPanic: text}                                            panic in Rust (tests/e2e)
//   {job, memory: true}                  bytes of this instance's wasm memory (tests/e2e)
// out: {job, model} (SMART loaded), {job, k, n, rollout, ms}, {job, scores, ms}, {job, memory},
// {job, error};
// a Rust panic (a wasm trap) answers {job, error, panic: true} with the panic message, after
// which the page replaces this worker: the trapped instance's state cannot be trusted.
import init, * as wasm from "./pkg/stopgo-web.js";
import { ensureSmart } from "./smart.js";

const ready = init();
let batch = null; // {job, run}

onmessage = async (ev) => {
  const m = ev.data;
  try {
    await ready;
    if (m.setup) {
      const s = m.setup;
      if (s.method === "smart") {
        const info = await ensureSmart(wasm);
        if (info) postMessage({ job: m.job, model: info });
      }
      batch?.run.free();
      batch = { job: m.job, run: new wasm.SimRun(s.scenario, s.method, s.rollouts, BigInt(s.seed), s.argument ?? "", s.brake ?? "", s.horizon ?? 0) };
      postMessage({ job: m.job, ready: true });
    } else if (m.k !== undefined) {
      if (!batch || batch.job !== m.job) throw new Error(`rollout ${m.k} of job ${m.job} before its setup`);
      const t0 = performance.now();
      const n = m.n ?? 1;
      const rollout = n > 1 ? batch.run.run_batch(m.k, n) : batch.run.run_one(m.k);
      postMessage({ job: m.job, k: m.k, n, rollout, ms: performance.now() - t0 }, [rollout.buffer]);
    } else if (m.score) {
      const t0 = performance.now();
      const scores = wasm.scoreRollouts(m.score.scenario, m.score.rollouts, m.score.method);
      postMessage({ job: m.job, scores, ms: performance.now() - t0 });
    } else if (m.memory) {
      postMessage({ job: m.job, memory: (await ready).memory.buffer.byteLength });
    } else if (m.testHookPanic !== undefined) {
      wasm.testHookPanic(m.testHookPanic);
    }
  } catch (e) {
    const panic = e instanceof WebAssembly.RuntimeError ? wasm.lastPanic() : "";
    postMessage({ job: m.job, error: panic ? `internal error in a worker (it is restarted): ${panic}` : String(e.message ?? e), panic: !!panic });
  }
};
