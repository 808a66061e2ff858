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
window.stopgo = { ex, wasm, loadFile };
