// stopgo explorer: wires DOM events to the wasm Explorer; every computation happens in wasm.
async function loadWasm() {
  try {
    const m = await import("./pkg/stopgo_web.js");
    await m.default();
    return m;
  } catch (e) {
    // Built by trunk: its loader exposes the bindings on window.
    if (window.wasmBindings) return window.wasmBindings;
    return await new Promise((resolve) =>
      addEventListener("TrunkApplicationStarted", () => resolve(window.wasmBindings), { once: true }));
  }
}

import { ensureSmart } from "./smart.js";

const $ = (id) => document.getElementById(id);
const wasm = await loadWasm();
const ex = new wasm.Explorer("scene");
let playing = false, rate = 1, last = 0;

function showError(msg) {
  const e = $("error");
  e.textContent = msg;
  e.hidden = !msg;
}

function refreshList(json) {
  const rows = JSON.parse(json);
  const body = $("list").querySelector("tbody");
  body.innerHTML = "";
  rows.forEach((r, i) => {
    const tr = document.createElement("tr");
    tr.dataset.index = i;
    if (i === ex.selected()) tr.className = "selected";
    for (const v of [r.id, r.vehicles, r.duration_s.toFixed(1), r.mean_speed.toFixed(1)]) {
      const td = document.createElement("td");
      td.textContent = v;
      tr.appendChild(td);
    }
    tr.onclick = () => { ex.select(i); refreshList(ex.list()); sync(); };
    body.appendChild(tr);
  });
  $("status").textContent = `${rows.length} scenario(s) loaded`;
}

function sync() {
  $("scrub").max = Math.max(0, ex.num_steps() - 1);
  $("scrub").value = ex.step();
  $("clock").textContent = `${(ex.step() / 10).toFixed(1)} s`;
  ex.draw();
  ex.draw_timespace("ts-log", "ts-sim");
}

async function loadFile(name, bytes) {
  try {
    refreshList(ex.load(name, bytes));
    showError("");
    sync();
  } catch (e) {
    // The explorer keeps whatever was loaded before.
    showError(String(e.message ?? e));
  }
}

$("file").onchange = async (ev) => {
  for (const f of ev.target.files) await loadFile(f.name, new Uint8Array(await f.arrayBuffer()));
};
const drop = $("drop");
for (const target of [drop, $("scene")]) {
  target.ondragover = (e) => { e.preventDefault(); drop.classList.add("over"); };
  target.ondragleave = () => drop.classList.remove("over");
  target.ondrop = async (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    for (const f of e.dataTransfer.files) await loadFile(f.name, new Uint8Array(await f.arrayBuffer()));
  };
}
$("sample").onclick = async () => {
  const r = await fetch("assets/sample.tfrecord");
  if (!r.ok) return showError(`bundled sample missing (${r.status}): run scripts/build-web.sh`);
  await loadFile("sample.tfrecord", new Uint8Array(await r.arrayBuffer()));
};
$("play").onclick = () => { playing = !playing; $("play").textContent = playing ? "pause" : "play"; };
$("back").onclick = () => { ex.set_step(Math.floor(ex.step()) - 1); sync(); };
$("fwd").onclick = () => { ex.set_step(Math.floor(ex.step()) + 1); sync(); };
$("scrub").oninput = (e) => { ex.set_step(Number(e.target.value)); sync(); };
$("rate").onchange = (e) => { rate = Number(e.target.value); };
$("follow").onchange = (e) => { ex.follow(Number(e.target.value)); sync(); };

const canvas = $("scene");
let drag = null;
canvas.onmousedown = (e) => { drag = [e.offsetX, e.offsetY]; };
addEventListener("mouseup", () => { drag = null; });
canvas.onmousemove = (e) => {
  if (drag) {
    ex.pan(e.offsetX - drag[0], e.offsetY - drag[1]);
    drag = [e.offsetX, e.offsetY];
    ex.draw();
  }
  const info = ex.hover(e.offsetX, e.offsetY);
  const tip = $("tooltip");
  if (!info) { tip.hidden = true; return; }
  const o = JSON.parse(info);
  const f = (v, d = 1) => (v === null || v === undefined ? "–" : v.toFixed(d));
  tip.textContent = `id ${o.id} (${o.type})\nspeed ${f(o.speed)} m/s\naccel ${f(o.acceleration, 2)} m/s²\ngap ${f(o.gap)} m`;
  tip.style.left = `${e.offsetX + 14}px`;
  tip.style.top = `${e.offsetY + 40}px`;
  tip.hidden = false;
};
canvas.onwheel = (e) => { e.preventDefault(); ex.zoom(e.deltaY < 0 ? 1.2 : 1 / 1.2, e.offsetX, e.offsetY); ex.draw(); };

function frame(ts) {
  if (playing && last) {
    const next = ex.step() + ((ts - last) / 100) * rate;
    ex.set_step(next);
    if (next >= ex.num_steps() - 1) { playing = false; $("play").textContent = "play"; }
    sync();
  }
  last = ts;
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);
$("status").textContent = "ready: open a file or load the bundled sample";
// --- simulate (Web Worker), what-if, scores
let worker = null;
// the page's query (e.g. ?backend=ndarray) goes on to the worker
try { worker = new Worker("worker.js" + location.search, { type: "module" }); } catch (e) { worker = null; }
let job = 0, lastRollouts = null, idmParams = "";
fetch("assets/idm_params.json").then((r) => (r.ok ? r.text() : "")).then((t) => { idmParams = t; });
const pending = new Map();
if (worker) worker.onmessage = (ev) => { const cb = pending.get(ev.data.job); if (cb) cb(ev.data); };

function simulate(method, rollouts, seed, brake) {
  return new Promise((resolve, reject) => {
    const id = ++job;
    const msg = { job: id, scenario: ex.scenario_bytes(), method, rollouts, seed, idm: method === "idm" ? idmParams : "", brake: brake ? JSON.stringify(brake) : "" };
    if (!worker) {
      // No module workers: run in the page (blocks while it runs).
      (method === "smart" ? ensureSmart(wasm) : Promise.resolve(null)).then(() => {
        const run = new wasm.SimRun(msg.scenario, method, rollouts, BigInt(seed), msg.idm, msg.brake);
        const t0 = performance.now();
        while (run.advance()) {}
        resolve({ done: true, ms: performance.now() - t0, rollouts: run.rollouts(), scores: run.scores() });
      }).catch(reject);
      return;
    }
    pending.set(id, (d) => {
      if (d.model) { $("status").textContent = `SMART ${d.model.name} loaded: ${d.model.params} parameters, ${d.model.tokens} tokens, ${d.model.precision}, ${d.model.backend}`; return; }
      if (d.progress !== undefined && !d.done) { $("simprog").value = d.progress; return; }
      pending.delete(id);
      if (d.error) reject(new Error(d.error)); else resolve(d);
    });
    worker.postMessage(msg);
  });
}

function addScores(label, d) {
  const s = JSON.parse(d.scores);
  const b = s.buckets;
  const tr = document.createElement("tr");
  tr.dataset.method = label;
  for (const v of [label, s.rollouts, b.realism_meta_metric.toFixed(4), b.kinematic_metrics.toFixed(4),
    b.interactive_metrics.toFixed(4), b.map_based_metrics.toFixed(4), b.min_ade.toFixed(3), d.ms.toFixed(0)]) {
    const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
  }
  $("scores").querySelector("tbody").appendChild(tr);
}

async function runAndShow(method, brake) {
  const rollouts = Number($("nroll").value), seed = Number($("seed").value);
  $("run").disabled = true; $("simprog").value = 0;
  try {
    const d = await simulate(method, rollouts, seed, brake);
    lastRollouts = d.rollouts;
    ex.show_rollout(lastRollouts, Math.min(Number($("rollout").value), rollouts - 1));
    addScores(brake ? `${method} + brake #${brake.object_id}` : method, d);
    $("simprog").value = 1; showError(""); sync();
  } catch (e) { showError(String(e.message ?? e)); }
  $("run").disabled = false;
}

$("run").onclick = () => runAndShow($("method").value, null);
$("rollout").onchange = () => { if (lastRollouts) { try { ex.show_rollout(lastRollouts, Number($("rollout").value)); sync(); } catch (e) { showError(String(e.message ?? e)); } } };
$("showlog").onclick = () => { ex.clear_simulation(); sync(); };
canvas.onclick = (e) => { const info = ex.hover(e.offsetX, e.offsetY); if (info) $("brake-id").value = JSON.parse(info).id; };
$("brake-run").onclick = () => {
  const id = Number($("brake-id").value);
  if (!Number.isFinite(id) || $("brake-id").value === "") return showError("click a vehicle first (its id goes into the what-if box)");
  const brake = { object_id: id, from_step: Math.round(Number($("brake-t").value) * 10), decel: Number($("brake-d").value), hold_steps: 0 };
  runAndShow($("method").value === "log" ? "idm" : $("method").value, brake);
};

// --- noise panel: one slider per ψ component
const comps = JSON.parse(wasm.noiseComponents());
for (const c of comps) {
  const l = document.createElement("label");
  l.innerHTML = `${c.name.replaceAll("_", " ")} <input type="range" min="0" max="${c.max}" step="${c.max / 100}" value="${c.i24_like}" data-name="${c.name}" /> <span></span> ${c.unit}`;
  const input = l.querySelector("input"), out = l.querySelector("span");
  out.textContent = Number(input.value).toPrecision(2);
  input.oninput = () => { out.textContent = Number(input.value).toPrecision(2); };
  $("noise-sliders").appendChild(l);
}
$("noise-apply").onclick = () => {
  const cfg = {};
  for (const i of $("noise-sliders").querySelectorAll("input")) cfg[i.dataset.name] = Number(i.value);
  try { ex.observe(JSON.stringify({ intensities: cfg }), BigInt($("seed").value)); showError(""); sync(); }
  catch (e) { showError(String(e.message ?? e)); }
};
$("noise-truth").onclick = () => { try { ex.observe("clean", 0n); sync(); } catch (e) { showError(String(e.message ?? e)); } };

window.stopgo = { ex, wasm, loadFile, simulate };
