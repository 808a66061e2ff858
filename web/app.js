// stopgo explorer: wires DOM events to the wasm Explorer; every computation happens in wasm
// (rollouts and scores in a pool of Web Workers, one per core).
// The bindings live in pkg/ in both builds (scripts/build-web.sh and trunk, web/Trunk.toml).
// `tag` (a query string) gives a fresh module instance, with its own wasm memory: the page
// starts one after a Rust panic (see recoverAfterPanic).
// `wasmMemory` is the instance's memory (its size is what tests/e2e/hostile.test.mjs bounds).
let wasmMemory = null;
async function loadWasm(tag = "") {
  try {
    const m = await import(`./pkg/stopgo-web.js${tag}`);
    wasmMemory = (await m.default()).memory;
    return m;
  } catch (e) {
    document.getElementById("status").textContent = `could not load pkg/stopgo-web.js: ${e.message ?? e}`;
    throw e;
  }
}

import { ensureSmart } from "./smart.js";

const $ = (id) => document.getElementById(id);
let wasm = await loadWasm();
let ex = new wasm.Explorer("scene");
let playing = false, rate = 1, last = 0;
// A trap inside wasm ("unreachable") carries the Rust panic message in lastPanic(). The
// trapped instance cannot be trusted afterwards (a method stopped half-way, its object stays
// borrowed), so the page starts a fresh one and loads its files into it again.
const errText = (e) => {
  const msg = String(e?.message ?? e);
  if (!(e instanceof WebAssembly.RuntimeError)) return msg;
  const panic = (wasm.lastPanic && wasm.lastPanic()) || `wasm trap: ${msg}`;
  const text = `internal error: ${panic}`;
  recoverAfterPanic(text);
  return `${text} (restarting the page's wasm module)`;
};
addEventListener("error", (ev) => { if (ev.error instanceof WebAssembly.RuntimeError) showError(errText(ev.error)); });
addEventListener("unhandledrejection", (ev) => { if (ev.reason instanceof WebAssembly.RuntimeError) showError(errText(ev.reason)); });

// The scenario files loaded so far ({name, source: File or bytes}: a File is read again from
// disk, not kept in memory) and the view as of the last good redraw: what a new instance gets.
const loaded = [];
let view = null, recovering = null, recoveries = 0;
function recoverAfterPanic(text) {
  if (recovering) return recovering;
  playing = false; $("play").textContent = "play";
  const keep = view, files = loaded.slice(), rollouts = lastRollouts;
  recovering = (async () => {
    try {
      wasm = await loadWasm(`?instance=${++recoveries}`);
      ex = new wasm.Explorer("scene");
      for (const f of files) ex.load(f.name, f.source instanceof Blob ? new Uint8Array(await f.source.arrayBuffer()) : f.source);
      if (keep && keep.selected < ex.count()) ex.select(keep.selected);
      if (files.length) refreshList(ex.list());
      fillLanes(); sizeCanvases();
      if (keep) {
        ex.set_mode(keep.mode); ex.set_ts_lane(keep.lane);
        if (rollouts) { try { ex.show_rollout(rollouts, Number($("rollout").value)); } catch { lastRollouts = null; } }
        ex.set_step(keep.step);
        if (keep.following >= 0) ex.follow(keep.following);
      }
      sync();
      showError(`${text} — the page restarted its wasm module and loaded its ${files.length} file(s) again`);
    } catch (e) {
      showError(`${text}; restarting the wasm module failed too (${e?.message ?? e}): reload the page`);
    } finally {
      recovering = null;
    }
  })();
  return recovering;
}

// Limits checked before a file is copied into wasm memory (the same as web/src/files.rs).
const MAX_FILE_BYTES = 512 * 2 ** 20;
const MAX_UNPACKED_BYTES = 2 ** 30;

// Reads a File, refusing one whose size, or gzip's recorded unpacked size, is over the limit.
async function readChecked(f) {
  const mib = (n) => `${(n / 2 ** 20).toFixed(0)} MiB`;
  if (f.size > MAX_FILE_BYTES) throw new Error(`${f.name}: ${mib(f.size)} is over the ${mib(MAX_FILE_BYTES)} limit of the page`);
  const head = new Uint8Array(await f.slice(0, 2).arrayBuffer());
  if (f.size >= 18 && head[0] === 0x1f && head[1] === 0x8b) {
    // ISIZE, the last 4 bytes: the unpacked size modulo 2^32 (the wasm side caps the rest).
    const unpacked = new DataView(await f.slice(f.size - 4).arrayBuffer()).getUint32(0, true);
    if (unpacked > MAX_UNPACKED_BYTES) throw new Error(`${f.name}: unpacks to ${mib(unpacked)}, over the ${mib(MAX_UNPACKED_BYTES)} limit of the page`);
  }
  return new Uint8Array(await f.arrayBuffer());
}

async function loadPicked(f) {
  let bytes;
  try { bytes = await readChecked(f); } catch (e) { return showError(errText(e)); }
  await loadFile(f.name, bytes, f);
}

function showError(msg) {
  const e = $("error");
  e.textContent = msg;
  e.hidden = !msg;
}

// --- canvases: fill the width, sharp on high-DPI screens
const heights = { scene: 460, legend: 40, "ts-log": 280, "ts-sim": 280, chart: 240 };
function sizeCanvases() {
  const dpr = window.devicePixelRatio || 1;
  ex.set_dpr(dpr);
  // a long straight road needs less height than a junction
  const a = ex.aspect();
  heights.scene = a > 0 ? Math.round(Math.min(560, Math.max(300, $("scene").clientWidth * a * 3 + 44))) : 460;
  for (const [id, h] of Object.entries(heights)) {
    const c = $(id);
    c.style.height = `${h}px`;
    const w = Math.max(50, c.clientWidth);
    c.width = Math.round(w * dpr);
    c.height = Math.round(h * dpr);
  }
  drawLegend();
}

function drawLegend() {
  const c = $("legend"), dpr = window.devicePixelRatio || 1;
  const g = c.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  const w = c.width / dpr, max = wasm.speedMax(), x0 = 70, x1 = Math.min(w - 20, 760);
  g.fillStyle = "#15181c"; g.fillRect(0, 0, w, 40);
  for (let x = x0; x < x1; x++) { g.fillStyle = wasm.speedColor(((x - x0) / (x1 - x0)) * max); g.fillRect(x, 13, 1, 12); }
  g.fillStyle = "#ddd"; g.font = "11px sans-serif";
  g.fillText("speed  m/s", 2, 11); g.fillText("km/h", 34, 38);
  for (let v = 0; v <= max; v += 5) { const x = x0 + (v / max) * (x1 - x0); g.fillRect(x, 9, 1, 4); g.fillText(String(v), x - 4, 10); }
  for (let k = 0; k <= max * 3.6; k += 20) { const x = x0 + (k / 3.6 / max) * (x1 - x0); g.fillRect(x, 25, 1, 4); g.fillText(String(k), x - 6, 38); }
}

// --- scenario list: sortable, filterable, draws at most 200 rows (whole shards stay fast)
let summaries = [], sortKey = null, sortDir = 1;
const MAX_ROWS = 200;
function parseFilter(text) {
  const keys = { veh: "vehicles", vehicles: "vehicles", speed: "mean_speed", slow: "slow_share" };
  const tests = [];
  for (const word of text.trim().split(/\s+/).filter(Boolean)) {
    const m = word.match(/^(veh|vehicles|speed|slow)(<=|>=|<|>|=)(-?[\d.]+)$/);
    if (!m) { const w = word.toLowerCase(); tests.push((r) => r.id.toLowerCase().includes(w)); continue; }
    const key = keys[m[1]], x = Number(m[3]) / (key === "slow_share" ? 100 : 1), op = m[2];
    tests.push((r) => { const v = r[key]; return op === "<" ? v < x : op === ">" ? v > x : op === "<=" ? v <= x : op === ">=" ? v >= x : Math.abs(v - x) < 1e-9; });
  }
  return (r) => tests.every((t) => t(r));
}
function renderList() {
  const keep = parseFilter($("list-filter").value);
  let rows = summaries.map((r, i) => ({ ...r, index: i })).filter(keep);
  if (sortKey) rows.sort((a, b) => (a[sortKey] < b[sortKey] ? -1 : a[sortKey] > b[sortKey] ? 1 : 0) * sortDir);
  const body = $("list").querySelector("tbody");
  const frag = document.createDocumentFragment();
  for (const r of rows.slice(0, MAX_ROWS)) {
    const tr = document.createElement("tr");
    tr.dataset.index = r.index;
    if (r.index === ex.selected()) tr.className = "selected";
    for (const v of [r.id, r.vehicles, r.mean_speed.toFixed(1), `${(100 * r.slow_share).toFixed(0)}%`]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    frag.appendChild(tr);
  }
  body.replaceChildren(frag);
  $("list-count").textContent = `(${rows.length} of ${summaries.length})`;
  $("list-more").textContent = rows.length > MAX_ROWS ? `showing ${MAX_ROWS} of ${rows.length}: filter or sort to see others` : "";
  for (const th of $("list").querySelectorAll("th")) th.className = th.dataset.key === sortKey ? (sortDir > 0 ? "asc" : "desc") : "";
}
$("list").querySelector("tbody").onclick = (e) => {
  const tr = e.target.closest("tr");
  if (!tr) return;
  ex.select(Number(tr.dataset.index));
  forgetScenario();
  renderList(); fillLanes(); sizeCanvases(); sync();
};
for (const th of $("list").querySelectorAll("th")) {
  th.onclick = () => { if (sortKey === th.dataset.key) sortDir = -sortDir; else { sortKey = th.dataset.key; sortDir = th.dataset.key === "id" ? 1 : -1; } renderList(); };
}
$("list-filter").oninput = renderList;
// What belonged to the previous scenario (rollouts, what-if vehicle, wave read-out).
function forgetScenario() {
  lastRollouts = null;
  $("brake-id").value = "";
  $("wave").textContent = "";
  renderScores();
}
function refreshList(json) {
  summaries = JSON.parse(json);
  renderList();
  $("status").textContent = `${summaries.length} scenario(s) loaded`;
}

// --- lanes for the time-space diagrams
function fillLanes() {
  const sel = $("ts-lane");
  const lanes = JSON.parse(ex.lanes());
  sel.replaceChildren(...lanes.map((l) => { const o = document.createElement("option"); o.value = l.index; o.textContent = `${l.label} · ${l.vehicles} veh`; return o; }));
  sel.value = String(ex.ts_lane());
}
$("ts-lane").onchange = (e) => { ex.set_ts_lane(Number(e.target.value)); sync(); };

function sync() {
  $("scrub").max = Math.max(0, ex.num_steps() - 1);
  $("scrub").value = ex.step();
  $("clock").textContent = `${(ex.step() / 10).toFixed(1)} s`;
  const f = ex.following();
  $("follow-state").textContent = f >= 0 ? `following vehicle ${f}` : "not following";
  $("unfollow").hidden = f < 0;
  ex.draw();
  ex.draw_timespace("ts-log", "ts-sim");
  ex.draw_vehicle_chart("chart");
  view = { selected: ex.selected(), step: ex.step(), following: f, lane: ex.ts_lane(), mode: $("mode").value };
}

// `source` is what a restarted instance loads again (the File, or the bytes themselves).
async function loadFile(name, bytes, source = bytes) {
  try {
    if (/\.binproto/.test(name)) return await loadSubmission(name, bytes);
    try {
      refreshList(ex.load(name, bytes));
      loaded.push({ name, source });
    } catch (e) {
      // a TFRecord of ScenarioRollouts (`stopgo rollout --out x.tfrecord`) is a submission
      try { return await loadSubmission(name, bytes); } catch { throw e; }
    }
    showError("");
    fillLanes(); sizeCanvases(); sync();
  } catch (e) {
    // The explorer keeps whatever was loaded before.
    showError(errText(e));
  }
}

$("file").onchange = async (ev) => {
  for (const f of ev.target.files) await loadPicked(f);
};
const drop = $("drop");
for (const target of [drop, $("scene")]) {
  target.ondragover = (e) => { e.preventDefault(); drop.classList.add("over"); };
  target.ondragleave = () => drop.classList.remove("over");
  target.ondrop = async (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    for (const f of e.dataTransfer.files) await loadPicked(f);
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

// --- camera
$("zoom-in").onclick = () => { ex.zoom_center(1.5); sync(); };
$("zoom-out").onclick = () => { ex.zoom_center(1 / 1.5); sync(); };
$("fit-road").onclick = () => { ex.fit_road(); sync(); };
$("fit-vehicles").onclick = () => { ex.fit_vehicles(); sync(); };
$("unfollow").onclick = () => { ex.follow(-1); sync(); };
$("follow-btn").onclick = () => {
  const id = ex.vehicle() >= 0 ? ex.vehicle() : Number($("brake-id").value || -1);
  if (id < 0) return showError("click a vehicle first: the camera follows the selected one");
  ex.follow(id); showError(""); sync();
};
$("mode").onchange = (e) => { try { ex.set_mode(e.target.value); sync(); } catch (err) { showError(errText(err)); } };

const canvas = $("scene");
let drag = null;
canvas.onmousedown = (e) => { drag = { x: e.offsetX, y: e.offsetY, moved: 0 }; };
// Cleared after the click that ends a drag has seen it; only this drag is cleared, since under load the
// browser may run the next mousedown (input goes first) before this timer.
addEventListener("mouseup", () => { const ended = drag; setTimeout(() => { if (drag === ended) drag = null; }, 0); });
canvas.onmousemove = (e) => {
  if (drag && e.buttons) {
    const dx = e.offsetX - drag.x, dy = e.offsetY - drag.y;
    drag.moved += Math.abs(dx) + Math.abs(dy);
    ex.pan(dx, dy);
    drag.x = e.offsetX; drag.y = e.offsetY;
    sync();
  }
  const info = ex.hover(e.offsetX, e.offsetY);
  const tip = $("tooltip");
  if (!info) { tip.hidden = true; return; }
  const o = JSON.parse(info);
  const f = (v, d = 1) => (v === null || v === undefined ? "–" : v.toFixed(d));
  tip.textContent = `vehicle ${o.id} (${o.type})${o.lane ? `, ${o.lane}` : ""}\nspeed ${f(o.speed)} m/s (${o.speed == null ? "–" : (o.speed * 3.6).toFixed(0)} km/h)\naccel ${f(o.acceleration, 2)} m/s²\ngap to leader ${f(o.gap)} m`;
  tip.style.left = `${canvas.offsetLeft + e.offsetX + 14}px`;
  tip.style.top = `${canvas.offsetTop + e.offsetY + 14}px`;
  tip.hidden = false;
};
canvas.onmouseleave = () => { $("tooltip").hidden = true; };
canvas.onclick = (e) => {
  if (drag && drag.moved > 4) return;
  const id = ex.click(e.offsetX, e.offsetY);
  if (id >= 0) $("brake-id").value = id;
  sync();
};
canvas.onwheel = (e) => { e.preventDefault(); ex.zoom(e.deltaY < 0 ? 1.2 : 1 / 1.2, e.offsetX, e.offsetY); sync(); };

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

// --- worker pool: one worker per core, each with its own wasm instance (and SMART model)
// `?workers=N` overrides the pool size (e.g. 1 to compare with a single worker).
const poolSize = Math.max(1, Math.min(Number(new URLSearchParams(location.search).get("workers")) || navigator.hardwareConcurrency || 1, 16));
// SMART rollouts per worker message (one network batch): by default each worker runs its share
// as one batch (a batch of 16 costs about what two of 8 do less one batch's fixed cost);
// `?chunk=N` caps it, for timing (smaller batches show the first rollout sooner).
const smartChunk = Math.max(1, Math.min(Number(new URLSearchParams(location.search).get("chunk")) || 32, 32));
// A worker whose wasm trapped (a Rust panic) answers with the message and is replaced by a
// fresh one; its job fails with that message, the others run on.
const pool = [];
const handlers = new Map();
let workerRestarts = 0;
function startWorker() {
  const w = new Worker("worker.js" + location.search, { type: "module" });
  w.onmessage = (ev) => {
    handlers.get(ev.data.job)?.(ev.data, w);
    const i = ev.data.panic ? pool.indexOf(w) : -1;
    if (i >= 0) { w.terminate(); pool[i] = startWorker(); workerRestarts++; }
  };
  return w;
}
try {
  for (let i = 0; i < poolSize; i++) pool.push(startWorker());
} catch { pool.length = 0; }
let job = 0, lastRollouts = null, lastJob = null, idmParams = "";
fetch("assets/idm_params.json").then((r) => (r.ok ? r.text() : "")).then((t) => { idmParams = t; });

// --- SMART sampling: the inputs start at the model's stored sampling (its config.json);
// Rust checks them (Sampling::parse) and names the settings that differ from the model's.
let smartConfig = "";
function fillSampling() {
  let s;
  try { s = JSON.parse(wasm.smartSampling(smartConfig)); } catch (e) { console.warn(errText(e)); s = JSON.parse(wasm.smartSampling("")); }
  $("top-k").value = s.top_k; $("top-p").value = s.top_p; $("temperature").value = s.temperature;
}
fillSampling();
const samplingFilled = fetch("assets/smart/config.json").then((r) => (r.ok ? r.text() : "")).catch(() => "").then((t) => { smartConfig = t; fillSampling(); });
const samplingChanges = () => wasm.smartSamplingChanges(`top_k=${$("top-k").value},top_p=${$("top-p").value},temperature=${$("temperature").value}`, smartConfig);

// Concatenated ScenarioRollouts encodings are one message with all joint scenes (protobuf
// appends repeated fields), so rollouts merge without decoding.
function concat(parts) {
  const out = new Uint8Array(parts.reduce((n, p) => n + p.length, 0));
  let at = 0;
  for (const p of parts) { out.set(p, at); at += p.length; }
  return out;
}

function scoreInWorker(scenario, rollouts, method) {
  if (!pool.length) return Promise.resolve({ scores: wasm.scoreRollouts(scenario, rollouts, method) });
  return new Promise((resolve, reject) => {
    const id = ++job;
    handlers.set(id, (d) => { handlers.delete(id); if (d.error) reject(new Error(d.error)); else resolve(d); });
    pool[id % pool.length].postMessage({ job: id, score: { scenario, rollouts, method } });
  });
}

// Runs `rollouts` rollouts over the pool; onRollout(k, bytes, done) as each one lands;
// `sampling`: SMART's settings that differ from the model's (see samplingChanges).
function simulate(method, rollouts, seed, brake, horizon, onRollout = () => {}, sampling = "") {
  const argument = method === "idm" ? idmParams : method === "smart" ? sampling : "";
  const setup = { scenario: ex.scenario_bytes(), method, rollouts, seed, argument, brake: brake ? JSON.stringify(brake) : "", horizon };
  const t0 = performance.now();
  if (!pool.length) {
    // No module workers: run in the page (blocks while it runs).
    return (method === "smart" ? ensureSmart(wasm) : Promise.resolve(null)).then(() => {
      const run = new wasm.SimRun(setup.scenario, method, rollouts, BigInt(seed), setup.argument, setup.brake, horizon);
      const parts = [];
      for (let k = 0; k < rollouts; k++) { parts.push(run.run_one(k)); onRollout(k, parts[k], k + 1); }
      const all = concat(parts);
      return { ms: performance.now() - t0, rollouts: all, scores: wasm.scoreRollouts(setup.scenario, all, run.method()), workers: 0 };
    });
  }
  return new Promise((resolve, reject) => {
    const id = ++job;
    const parts = new Array(rollouts);
    let next = 0, done = 0, failed = false;
    const used = pool.slice(0, Math.min(pool.length, rollouts));
    // SMART runs several rollouts as one batch through the network: each worker takes its
    // share at once (up to ?chunk=N; results stream in as each batch lands); the other
    // methods go singly.
    const chunk = method === "smart" ? Math.max(1, Math.min(smartChunk, Math.ceil(rollouts / used.length))) : 1;
    handlers.set(id, (d, w) => {
      if (failed) return;
      if (d.error) { failed = true; handlers.delete(id); return reject(new Error(d.error)); }
      if (d.model) { $("status").textContent = `SMART ${d.model.name} loaded in each of ${used.length} workers: ${d.model.params} parameters, ${d.model.tokens} tokens, ${d.model.precision}, ${d.model.backend}`; return; }
      if (d.k !== undefined) {
        parts[d.k] = d.rollout; done += d.n ?? 1;
        onRollout(d.k, d.rollout, done);
      }
      if (d.ready || d.k !== undefined) {
        if (next < rollouts) {
          const n = Math.min(chunk, rollouts - next);
          w.postMessage({ job: id, k: next, n });
          next += n;
        }
        else if (done >= rollouts) {
          handlers.delete(id);
          const ms = performance.now() - t0;
          const all = concat(parts.filter(Boolean));
          scoreInWorker(setup.scenario, all, policyName(method, brake))
            .then((s) => resolve({ ms, rollouts: all, scores: s.scores, workers: used.length }), reject);
        }
      }
    });
    for (const w of used) w.postMessage({ job: id, setup });
  });
}
const policyName = (method, brake) => ({ log: "log_replay", cv: "constant_speed" }[method] ?? method) + (brake ? `+brake#${brake.object_id}` : "");

// --- score table: one row per method × rollout count, best per column marked
const scoreRows = new Map();
const COLS = [
  ["realism", (s) => s.buckets.realism_meta_metric, 4, 1], ["kinematic", (s) => s.buckets.kinematic_metrics, 4, 1],
  ["interactive", (s) => s.buckets.interactive_metrics, 4, 1], ["map-based", (s) => s.buckets.map_based_metrics, 4, 1],
  ["minADE", (s) => s.buckets.min_ade, 3, -1], ["ms", (s, d) => d.ms, 0, -1],
  ["speed", (s) => s.challenge_2025.linear_speed_likelihood, 4, 1], ["accel", (s) => s.challenge_2025.linear_acceleration_likelihood, 4, 1],
  ["collision", (s) => s.challenge_2025.collision_indication_likelihood, 4, 1], ["TTC", (s) => s.challenge_2025.time_to_collision_likelihood, 4, 1],
  ["road edge", (s) => s.challenge_2025.distance_to_road_edge_likelihood, 4, 1], ["offroad", (s) => s.challenge_2025.offroad_indication_likelihood, 4, 1],
];
function addScores(label, d) {
  const s = JSON.parse(d.scores);
  const key = `${ex.scenario_id()}|${label}|${s.rollouts}`;
  scoreRows.set(key, { label, rollouts: s.rollouts, values: COLS.map(([, f]) => f(s, d)) });
  renderScores();
}
function renderScores() {
  const rows = [...scoreRows.entries()].filter(([k]) => k.startsWith(`${ex.scenario_id()}|`)).map(([, r]) => r);
  const best = COLS.map(([, , , dir], c) => rows.reduce((b, r) => (b === null || r.values[c] * dir > b * dir ? r.values[c] : b), null));
  const body = $("scores").querySelector("tbody");
  body.replaceChildren(...rows.map((r) => {
    const tr = document.createElement("tr");
    tr.dataset.method = r.label;
    const cell = (v, cls = "") => { const td = document.createElement("td"); td.textContent = v; if (cls) td.className = cls; tr.appendChild(td); };
    cell(r.label); cell(r.rollouts);
    COLS.forEach(([, , digits], c) => {
      const cls = [c >= 6 ? "comp" : "", rows.length > 1 && r.values[c] === best[c] ? "best" : ""].join(" ").trim();
      cell(r.values[c].toFixed(digits), cls);
    });
    return tr;
  }));
}
$("components").onchange = (e) => { $("scores").classList.toggle("show-comp", e.target.checked); };

const horizonSteps = () => {
  const h = Number($("horizon").value);
  if (!Number.isFinite(h) || h < 1 || h > 60) throw new Error(`horizon ${$("horizon").value} s: choose 1 to 60 s`);
  return Math.round(h * 10);
};

async function runAndShow(method, brake) {
  // a sampling setting out of range is Rust's message, and nothing runs
  let sampling = "";
  if (method === "smart") {
    await samplingFilled;
    try { sampling = samplingChanges(); } catch (e) { return showError(errText(e)); }
  }
  const rollouts = Number($("nroll").value), seed = Number($("seed").value);
  $("run").disabled = $("brake-run").disabled = true;
  $("simprog").max = rollouts; $("simprog").value = 0; $("simcount").textContent = `0/${rollouts} rollouts`;
  let shown = false;
  const want = () => Math.min(Number($("rollout").value), rollouts - 1);
  try {
    const horizon = horizonSteps();
    const onRollout = (k, bytes, done) => {
      $("simprog").value = done; $("simcount").textContent = `${done}/${rollouts} rollouts`;
      // stream: the first rollout to land is shown at once, the chosen one when it lands
      if (!shown || k === want()) {
        try { ex.show_rollout(bytes, 0); shown = true; if (window.stopgo.firstRolloutAt === null) window.stopgo.firstRolloutAt = performance.now(); sync(); } catch (e) { showError(errText(e)); }
      }
    };
    window.stopgo.firstRolloutAt = null;
    const d = await simulate(method, rollouts, seed, brake, horizon, onRollout, sampling);
    lastRollouts = d.rollouts;
    ex.show_rollout(lastRollouts, want());
    // settings other than the model's own get rows of their own: `smart@top_k=1,temperature=0.5`
    const name = sampling ? `${method}@${sampling}` : method;
    const label = brake ? `${name} + brake #${brake.object_id}${horizon !== 80 ? ` (${horizon / 10} s)` : ""}` : `${name}${horizon !== 80 ? ` (${horizon / 10} s)` : ""}`;
    addScores(label, d);
    lastJob = { method, sampling, rollouts, ms: d.ms, workers: d.workers };
    if (brake) showWave(brake);
    showError(""); fillLanes(); sync();
  } catch (e) { showError(errText(e)); }
  $("run").disabled = $("brake-run").disabled = false;
}

function showWave(brake) {
  const w = JSON.parse(ex.wave(brake.object_id, brake.from_step));
  window.stopgo.lastWave = w;
  const reacted = w.filter((r) => r.t_drop !== null).slice(0, 6);
  if (!w.length) { $("wave").textContent = `vehicle ${brake.object_id} has no followers in its lane`; return; }
  const parts = reacted.map((r) => `#${r.id} (${r.behind.toFixed(0)} m behind) ${r.v0.toFixed(1)} → ${r.vmin.toFixed(1)} m/s from ${r.t_drop.toFixed(1)} s`);
  let speed = "";
  if (reacted.length >= 2) {
    const a = reacted[0], b = reacted[reacted.length - 1];
    if (b.t_drop > a.t_drop) speed = ` · its onset travels upstream at ${((b.behind - a.behind) / (b.t_drop - a.t_drop)).toFixed(1)} m/s`;
  }
  $("wave").textContent = `wave behind #${brake.object_id}: ${parts.join("; ") || "no follower slowed by 1 m/s"}${speed}`;
}

$("run").onclick = () => { ex.set_brake(-1); runAndShow($("method").value, null); };
$("rollout").onchange = () => { if (lastRollouts) { try { ex.show_rollout(lastRollouts, Number($("rollout").value)); sync(); } catch (e) { showError(errText(e)); } } };
$("showlog").onclick = () => { ex.clear_simulation(); sync(); };
$("brake-pick").onclick = () => {
  const id = ex.suggest_brake();
  if (id < 0) return showError("no vehicle here has a follower in its lane");
  $("brake-id").value = id; ex.follow(id); ex.set_brake(id); fillLanes(); sync();
};
$("brake-run").onclick = () => {
  const id = Number($("brake-id").value);
  if (!Number.isFinite(id) || $("brake-id").value === "") return showError("click a vehicle first (its id goes into the what-if box)");
  const brake = { object_id: id, from_step: Math.round(Number($("brake-t").value) * 10), decel: Number($("brake-d").value), hold_steps: 0 };
  ex.set_brake(id); ex.set_vehicle(id); fillLanes();
  runAndShow($("method").value === "log" ? "idm" : $("method").value, brake);
};

// --- submissions: score a file's rollouts on the matching loaded scenario
async function loadSubmission(name, bytes) {
  const info = JSON.parse(ex.load_submission(name, bytes));
  const m = info.matched.find((x) => x.index === ex.selected()) ?? info.matched[0];
  if (m.index !== ex.selected()) { ex.select(m.index); forgetScenario(); renderList(); fillLanes(); sizeCanvases(); }
  const r = ex.submission_rollouts(m.scenario_id);
  ex.show_rollout(r, 0);
  lastRollouts = r;
  sync();
  const t0 = performance.now();
  const d = await scoreInWorker(ex.scenario_bytes(), r, info.method);
  addScores(`${info.method} (file)`, { ...d, ms: performance.now() - t0 });
  $("status").textContent = `${name}: ${info.matched.length} scenario(s) matched${info.unmatched ? `, ${info.unmatched} not loaded` : ""}; showing ${m.scenario_id}, ${m.rollouts} rollouts`;
  showError("");
}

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
  catch (e) { showError(errText(e)); }
};
$("noise-truth").onclick = () => { try { ex.observe("clean", 0n); sync(); } catch (e) { showError(errText(e)); } };

sizeCanvases();
new ResizeObserver(() => { sizeCanvases(); sync(); }).observe($("stage"));
matchMedia(`(resolution: ${window.devicePixelRatio}dppx)`).addEventListener?.("change", () => { sizeCanvases(); sync(); });

window.stopgo = {
  get ex() { return ex; }, get wasm() { return wasm; }, loadFile, simulate, poolSize: pool.length, firstRolloutAt: null, lastWave: null,
  get lastJob() { return lastJob; }, get lastRollouts() { return lastRollouts; }, get recoveries() { return recoveries; }, get workerRestarts() { return workerRestarts; },
  // Test hooks (tests/e2e): a real Rust panic, through the page's own error paths.
  testHooks: {
    // inside an Explorer method (its object stays borrowed, as after a bug); resolves when
    // the page has restarted its wasm instance
    panic(text) { try { ex.test_hook_panic(text); } catch (e) { showError(errText(e)); } return recovering; },
    // in worker 0 of the pool; resolves with the message the page shows
    workerPanic(text) {
      if (!pool.length) return Promise.resolve("no workers");
      return new Promise((resolve) => {
        const id = ++job;
        handlers.set(id, (d) => { handlers.delete(id); showError(d.error); resolve(d.error); });
        pool[0].postMessage({ job: id, testHookPanic: text });
      });
    },
    // bytes of wasm memory in the page's instance and in each worker's (memory never shrinks,
    // so a file that made wasm allocate its declared length shows here)
    async memory() {
      const workers = await Promise.all(pool.map((w) => new Promise((resolve) => {
        const id = ++job;
        handlers.set(id, (d) => { handlers.delete(id); resolve(d.memory ?? -1); });
        w.postMessage({ job: id, memory: true });
      })));
      return { page: wasmMemory?.buffer.byteLength ?? -1, workers, jsHeap: performance.memory?.usedJSHeapSize ?? -1 };
    },
  },
};
$("status").textContent = `ready: open a file or load the bundled sample (${pool.length} workers)`;
