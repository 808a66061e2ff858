// End-to-end: the built page (web/dist) on localhost, driven in Debian's Chromium.
// Viewing (default zoom, buttons, pan, fit road, follow by click, hover, lanes, resize, DPR),
// the worker pool (IDM and 32 SMART rollouts, timed), a what-if wave over a 20 s horizon (IDM and SMART), the
// score table, SMART's sampling inputs, a WOSAC submission scored on its scenario, a large
// scenario list, bad input, and a Rust panic in the page and in a worker (message shown, the
// scene stays usable).
// Usage: node explorer.test.mjs [DIST_DIR] (default ../../web/dist); screenshots go to
// $E2E_OUT (default tests/e2e/out); prints a `timing {...}` line and "N passed, N failed".
// E2E_SMOKE=1 runs only the first checks (page, sample, viewing, IDM pool, panics).
import { chromium } from "playwright-core";
import { serve } from "./serve.mjs";
import { readFile, writeFile, mkdir, access } from "node:fs/promises";
import { join, resolve } from "node:path";
import { gzipSync } from "node:zlib";

const here = new URL(".", import.meta.url).pathname;
const dist = resolve(process.argv[2] ?? join(here, "../../web/dist"));
const out = resolve(process.env.E2E_OUT ?? join(here, "out"));
const shared = resolve(process.env.STOPGO_SHARED ?? join(here, "../../../shared"), "data");
await mkdir(out, { recursive: true });
const { url, close: closeServer } = await serve(dist);

let passed = 0, failed = 0;
function check(name, ok, detail = "") {
  if (ok) { passed++; console.log(`ok   ${name} ${detail}`); } else { failed++; console.log(`FAIL ${name} ${detail}`); }
}
const exists = (p) => access(p).then(() => true, () => false);

// TFRecord framing with masked CRC32C, to write test shards.
const CRC = new Uint32Array(256).map((_, n) => { let c = n; for (let k = 0; k < 8; k++) c = c & 1 ? 0x82f63b78 ^ (c >>> 1) : c >>> 1; return c >>> 0; });
const crc32c = (b) => { let c = ~0; for (const x of b) c = CRC[(c ^ x) & 0xff] ^ (c >>> 8); return ~c >>> 0; };
const masked = (b) => (((crc32c(b) >>> 15) | (crc32c(b) << 17)) + 0xa282ead8) >>> 0;
function frame(payload) {
  const head = Buffer.alloc(12), tail = Buffer.alloc(4);
  head.writeBigUInt64LE(BigInt(payload.length)); head.writeUInt32LE(masked(head.subarray(0, 8)), 8);
  tail.writeUInt32LE(masked(payload));
  return Buffer.concat([head, payload, tail]);
}
function records(buf) {
  const out = [];
  for (let at = 0; at < buf.length;) { const n = Number(buf.readBigUInt64LE(at)); out.push(buf.subarray(at + 12, at + 12 + n)); at += 16 + n; }
  return out;
}
const varint = (b, at) => { let v = 0, k = 0, x; do { x = b[at++]; v += (x & 0x7f) * 2 ** k; k += 7; } while (x & 0x80); return [v, at]; };
// Bytes of the payload of a length-delimited field `b` (tag and length skipped).
const varintLen = (b) => { let at = 0; [, at] = varint(b, 0); const [n] = varint(b, at); return n; };
const encVarint = (v) => { const o = []; do { o.push((v & 0x7f) | (v > 0x7f ? 0x80 : 0)); v = Math.floor(v / 128); } while (v > 0); return Buffer.from(o); };
// Top-level protobuf fields of a message: [field, bytes of the whole field].
function fields(b) {
  const out = [];
  for (let at = 0; at < b.length;) {
    const start = at; let tag; [tag, at] = varint(b, at);
    const wire = tag & 7;
    if (wire === 0) [, at] = varint(b, at); else if (wire === 1) at += 8; else if (wire === 5) at += 4;
    else if (wire === 2) { let n; [n, at] = varint(b, at); at += n; } else throw new Error(`wire type ${wire}`);
    out.push([Math.floor(tag / 8), b.subarray(start, at)]);
  }
  return out;
}
// `n` small scenarios from the sample's first: the first 1..6 of its tracks, no map, new ids.
function makeShard(sample, n) {
  const f = fields(records(sample)[0]).filter(([k]) => ![4, 5, 6, 8, 11].includes(k));
  const tracks = f.filter(([k]) => k === 2).map(([, b]) => b), rest = f.filter(([k]) => k !== 2).map(([, b]) => b);
  const out = [];
  for (let i = 0; i < n; i++) {
    const id = Buffer.from(`shard-${String(i).padStart(5, "0")}`);
    out.push(frame(Buffer.concat([Buffer.from([0x2a]), encVarint(id.length), id, ...rest, ...tracks.slice(0, 1 + (i % 6))])));
  }
  return Buffer.concat(out);
}

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"],
});
const timing = {};
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1200 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  const ready = () => page.waitForFunction(() => document.getElementById("status").textContent.startsWith("ready"), null, { timeout: 60000 });
  const loadSample = async () => {
    await page.click("#sample");
    await page.waitForFunction(() => document.querySelectorAll("#list tbody tr").length > 0, null, { timeout: 60000 });
  };
  const ex = (expr) => page.evaluate(`(() => { const ex = window.stopgo.ex; return ${expr}; })()`);
  // uncaught errors inside a worker reach only its Worker object: record them there
  const recordWorkerErrors = (pg) => pg.addInitScript(() => {
    const W = window.Worker;
    window.__workerErrors = [];
    window.Worker = class extends W {
      constructor(...a) {
        super(...a);
        this.addEventListener("error", (e) => window.__workerErrors.push(e.message || "error event"));
        this.addEventListener("messageerror", () => window.__workerErrors.push("messageerror"));
      }
    };
  });
  const workerErrors = async (pg) => errors.push(...(await pg.evaluate(() => window.__workerErrors || [])).map((m) => `worker: ${m}`));
  await recordWorkerErrors(page);
  await page.goto(url);
  await ready();
  const cores = await page.evaluate(() => navigator.hardwareConcurrency);
  const poolSize = await page.evaluate(() => window.stopgo.poolSize);
  check("page loads the wasm module with one worker per core", poolSize === Math.min(cores, 16), `(${poolSize} workers, ${cores} cores)`);

  await loadSample();
  const rows = await page.locator("#list tbody tr").count();
  check("bundled sample lists scenarios", rows > 0, `(${rows})`);

  // The sample scenario closest to 32 vehicles (the larger on a tie): viewing, what-if, timing.
  const counts = await page.locator("#list tbody tr").evaluateAll((trs) => trs.map((tr) => Number(tr.children[1].textContent)));
  const gap = (c) => Math.abs(c - 32) - c / 1000;
  const busiest = counts.reduce((best, c, i) => (gap(c) < gap(counts[best]) ? i : best), 0);
  await page.locator("#list tbody tr").nth(busiest).click();

  // --- viewing
  const geo = await page.evaluate(() => {
    const c = document.getElementById("scene"), st = document.getElementById("stage");
    return { css: c.clientWidth, px: c.width, stage: st.clientWidth, dpr: devicePixelRatio };
  });
  check("canvas fills the stage width at device pixels", geo.css >= geo.stage - 2 && geo.px === Math.round(geo.css * geo.dpr), JSON.stringify(geo));
  const scale0 = await ex("ex.scale()");
  check("default view: vehicles readable (≥ 3 px/m, a car ≥ 13 px)", scale0 >= 3, `(${scale0.toFixed(2)} px/m)`);
  const hint = await page.locator("#camera .hint").textContent();
  check("zoom/pan hint is visible", (await page.locator("#camera .hint").isVisible()) && /zoom/.test(hint) && /drag/.test(hint));

  await page.click("#fit-road");
  const scaleRoad = await ex("ex.scale()");
  check("fit road zooms out to the whole road", scaleRoad < scale0, `(${scaleRoad.toFixed(3)} px/m)`);
  await page.locator("#scene").screenshot({ path: join(out, "fit-road.png") });

  await page.click("#fit-vehicles");
  for (let i = 0; i < 2; i++) await page.click("#zoom-in");
  const scaleZoom = await ex("ex.scale()");
  check("zoom buttons zoom in (×1.5 each)", Math.abs(scaleZoom / scale0 - 2.25) < 1e-6, `(${scaleZoom.toFixed(2)} px/m)`);

  // Follow by clicking the vehicle nearest the centre; hover shows its numbers.
  const box = await page.locator("#scene").boundingBox();
  const target = await page.evaluate(() => {
    const ex = window.stopgo.ex, c = document.getElementById("scene");
    let best = null;
    for (let id = 0; id < 5000; id++) {
      const p = ex.screen_of(id);
      if (p.length !== 2 || p[0] < 20 || p[1] < 20 || p[0] > c.clientWidth - 20 || p[1] > c.clientHeight - 80) continue;
      const d = Math.hypot(p[0] - c.clientWidth / 2, p[1] - (c.clientHeight - 44) / 2);
      if (!best || d < best.d) best = { id, x: p[0], y: p[1], d };
    }
    return best;
  });
  check("a vehicle is on screen", target !== null, JSON.stringify(target));
  await page.mouse.move(box.x + target.x, box.y + target.y);
  await page.waitForSelector("#tooltip:not([hidden])", { timeout: 5000 });
  const tip = await page.locator("#tooltip").textContent();
  check("hover shows id, speed, acceleration, gap to leader", tip.includes(`vehicle ${target.id}`) && /speed [\d.]+ m\/s/.test(tip) && /accel/.test(tip) && /gap to leader/.test(tip), JSON.stringify(tip));
  const hovered = JSON.parse(await ex(`ex.hover(${target.x}, ${target.y})`));
  check("zoomed boxes are ≥ 20 px long", hovered.length * scaleZoom >= 20, `(${(hovered.length * scaleZoom).toFixed(1)} px)`);
  await page.locator("#scene").screenshot({ path: join(out, "zoom.png") });
  await page.mouse.click(box.x + target.x, box.y + target.y);
  check("clicking a vehicle follows it", (await ex("ex.following()")) === target.id && (await page.locator("#follow-state").textContent()).includes(String(target.id)));
  for (let i = 0; i < 15; i++) await page.click("#fwd");
  const followed = await ex(`ex.screen_of(${target.id})`);
  const cw = await page.evaluate(() => document.getElementById("scene").clientWidth);
  await page.click("#unfollow");
  const unfollowed = await ex("ex.following()");
  await page.click("#follow-btn");
  check("stop following / follow vehicle buttons", unfollowed === -1 && (await ex("ex.following()")) === target.id);
  check("the followed vehicle stays centred while time runs", followed.length === 2 && Math.abs(followed[0] - cw / 2) < 1, JSON.stringify(followed));

  // Drag pans (and stops following).
  const c0 = await ex("ex.view_center()");
  await page.mouse.move(box.x + 300, box.y + 200);
  await page.mouse.down();
  await page.mouse.move(box.x + 400, box.y + 200, { steps: 5 });
  await page.mouse.up();
  const c1 = await ex("ex.view_center()");
  check("drag pans the view by the dragged metres", Math.abs((c0[0] - c1[0]) - 100 / scaleZoom) < 0.5 && (await ex("ex.following()")) === -1, `(${(c0[0] - c1[0]).toFixed(2)} m)`);

  // The same drag when the press arrives before the timer of the click that ended the last one
  // (what a loaded browser does: input runs before timers): the whole drag still pans.
  const c2 = await ex("ex.view_center()");
  await page.evaluate(async () => {
    const c = document.getElementById("scene");
    const r = c.getBoundingClientRect();
    const at = (type, dx, buttons) => new MouseEvent(type, { clientX: r.left + 300 + dx, clientY: r.top + 200, buttons, bubbles: true });
    window.dispatchEvent(new MouseEvent("mouseup"));
    c.dispatchEvent(at("mousedown", 0, 1));
    for (let i = 1; i <= 5; i++) {
      await new Promise((res) => setTimeout(res, 0));
      c.dispatchEvent(at("mousemove", 20 * i, 1));
    }
    c.dispatchEvent(at("mouseup", 100, 0));
  });
  const c3 = await ex("ex.view_center()");
  check("a drag pressed before the last click's timer ran pans by all of it", Math.abs((c2[0] - c3[0]) - 100 / scaleZoom) < 0.5, `(${(c2[0] - c3[0]).toFixed(2)} m)`);

  // Wheel zooms about the pointer; a click on the overview strip moves the camera there.
  await page.mouse.move(box.x + 500, box.y + 200);
  await page.mouse.wheel(0, -100);
  await page.waitForFunction((s) => window.stopgo.ex.scale() > s, scaleZoom, { timeout: 5000 }).catch(() => {});
  const scaleWheel = await ex("ex.scale()");
  check("wheel zooms in", Math.abs(scaleWheel / scaleZoom - 1.2) < 1e-6, `(${scaleWheel.toFixed(2)} px/m)`);
  await page.mouse.click(box.x + 60, box.y + box.height - 20);
  const left = await ex("ex.view_center()");
  await page.mouse.click(box.x + box.width - 60, box.y + box.height - 20);
  const right = await ex("ex.view_center()");
  check("clicking the overview strip moves the camera along the road", Math.abs(right[0] - left[0]) > 300, `(${left[0].toFixed(0)} ↔ ${right[0].toFixed(0)} m)`);

  // Lanes: one lane per time-space diagram, chosen by the user.
  const lanes = await page.locator("#ts-lane option").allTextContents();
  check("time-space lane choice lists the lanes", lanes.length >= 2, JSON.stringify(lanes));
  const tsPixels = () => page.evaluate(() => { const c = document.getElementById("ts-log"); return Array.from(c.getContext("2d").getImageData(0, 0, c.width, c.height).data.filter((_, i) => i % 4 === 1 && i % 997 === 1)).join(","); });
  const before = await tsPixels();
  const other = (await ex("ex.ts_lane()")) === 0 ? "1" : "0";
  await page.selectOption("#ts-lane", other);
  check("choosing a lane redraws its diagram", (await ex("ex.ts_lane()")) === Number(other) && (await tsPixels()) !== before);

  // Resize: the canvas follows the window.
  await page.setViewportSize({ width: 1000, height: 1200 });
  await page.waitForFunction((w) => { const c = document.getElementById("scene"); return c.clientWidth < w - 100 && c.width === Math.round(c.clientWidth * devicePixelRatio); }, geo.css, { timeout: 5000 }).catch(() => {});
  const geo2 = await page.evaluate(() => { const c = document.getElementById("scene"); return { css: c.clientWidth, px: c.width }; });
  check("canvas resizes with the window", geo2.css < geo.css && geo2.px === Math.round(geo2.css * geo.dpr), JSON.stringify(geo2));
  await page.setViewportSize({ width: 1400, height: 1200 });

  // --- the worker pool: IDM, first rollout visible within 1 s
  const runTimed = async (method, n, horizon = 8) => {
    const rowsBefore = await page.locator("#scores tbody tr").count();
    await page.selectOption("#method", method);
    await page.selectOption("#nroll", String(n));
    await page.fill("#horizon", String(horizon));
    await page.evaluate(() => { window.stopgo.clickedAt = performance.now(); document.getElementById("run").click(); });
    await page.waitForFunction(() => !document.getElementById("run").disabled, null, { timeout: 300000 });
    const err = (await page.locator("#error").isVisible()) ? await page.locator("#error").textContent() : "";
    const t = await page.evaluate(() => ({ first: window.stopgo.firstRolloutAt - window.stopgo.clickedAt, job: window.stopgo.lastJob }));
    return { err, rowsBefore, first: t.first, ms: t.job?.ms, workers: t.job?.workers, progress: await page.locator("#simcount").textContent() };
  };
  const idm = await runTimed("idm", 32);
  const idmRow = await page.locator("#scores tbody tr", { hasText: /^idm/ }).first().locator("td").allTextContents();
  check("IDM: 32 rollouts over the pool are scored", idm.err === "" && idmRow[1] === "32" && Number(idmRow[2]) > 0 && Number(idmRow[2]) <= 1, `(${idm.err || `realism ${idmRow[2]}, ${idm.ms?.toFixed(0)} ms, ${idm.workers} workers`})`);
  check("progress counts rollouts", idm.progress === "32/32 rollouts", idm.progress);
  check("first IDM rollout visible ≤ 1 s after simulate", idm.first > 0 && idm.first <= 1000, `(${idm.first.toFixed(0)} ms)`);
  timing.idm_first_rollout_ms = Math.round(idm.first);
  timing.idm_32_rollouts_ms = Math.round(idm.ms);

  // --- a real Rust panic (test hooks of web/src/explorer.rs and lib.rs, through the page's own error paths):
  // its message is shown, and the scene stays usable in a fresh wasm instance
  const sceneState = () => page.evaluate(() => { const ex = window.stopgo.ex; return { id: ex.scenario_id(), n: ex.count(), selected: ex.selected(), step: ex.step(), lane: ex.ts_lane() }; });
  const s0 = await sceneState();
  await page.evaluate(() => { window.__trapped = window.stopgo.ex; });
  await page.evaluate(() => window.stopgo.testHooks.panic("e2e: a forced panic in the explorer"));
  const pmsg = await page.locator("#error").textContent();
  check("a Rust panic in the page shows its message", (await page.locator("#error").isVisible()) && /^internal error: stopgo panicked: panicked at web\/src\/explorer\.rs:\d+:\d+:\s+e2e: a forced panic in the explorer/.test(pmsg) && /restarted its wasm module/.test(pmsg), `(${pmsg.slice(0, 240)})`);
  const stale = await page.evaluate(() => { try { window.__trapped.selected(); return "still answers"; } catch (e) { return String(e.message ?? e); } });
  console.log(`info the trapped instance's explorer afterwards: ${stale.slice(0, 120)}`);
  const s1 = await sceneState();
  check("after the panic a fresh wasm instance has the same scene, step and lane", (await page.evaluate(() => window.stopgo.recoveries)) === 1 && JSON.stringify(s1) === JSON.stringify(s0) && (await page.locator("#list tbody tr").count()) === rows, `(${JSON.stringify(s1)})`);
  const afterPanic = await runTimed("idm", 8);
  check("IDM rollouts run and are scored after the page's panic", afterPanic.err === "" && afterPanic.progress === "8/8 rollouts", `(${afterPanic.err || afterPanic.progress})`);
  const wmsg = await page.evaluate(() => window.stopgo.testHooks.workerPanic("e2e: a forced panic in a worker"));
  check("a Rust panic in a worker shows its message", /^internal error in a worker \(it is restarted\): stopgo panicked: panicked at web\/src\/lib\.rs:\d+:\d+:\s+e2e: a forced panic in a worker/.test(wmsg) && (await page.locator("#error").textContent()) === wmsg, `(${wmsg.slice(0, 240)})`);
  const nAll = poolSize <= 8 ? 8 : 32; // the page's choices; enough to keep every worker busy
  const afterWorker = await runTimed("idm", nAll);
  const restarts = await page.evaluate(() => window.stopgo.workerRestarts);
  check("the worker is replaced and the whole pool runs rollouts again", afterWorker.err === "" && afterWorker.progress === `${nAll}/${nAll} rollouts` && afterWorker.workers === poolSize && restarts === 1, `(${afterWorker.err || `${afterWorker.workers} workers, ${restarts} restart`})`);

  // E2E_SMOKE=1 (the trunk-built page in scripts/test.sh) stops here.
  full: {
  if (process.env.E2E_SMOKE === "1") break full;

  // --- what-if: the braking wave travels upstream (IDM, 20 s horizon)
  const whatIf = async (method) => {
    await page.click("#showlog");
    await page.click("#brake-pick");
    const id = Number(await page.inputValue("#brake-id"));
    await page.selectOption("#method", method);
    await page.selectOption("#nroll", "1");
    await page.fill("#horizon", "20");
    await page.fill("#brake-t", "3");
    await page.fill("#brake-d", "6");
    await page.click("#brake-run");
    await page.waitForFunction(() => !document.getElementById("brake-run").disabled, null, { timeout: 300000 });
    const err = (await page.locator("#error").isVisible()) ? await page.locator("#error").textContent() : "";
    return { id, err, wave: await page.evaluate(() => window.stopgo.lastWave), steps: await ex("ex.num_steps()"), text: await page.locator("#wave").textContent() };
  };
  const w = await whatIf("idm");
  const [f1, ...rest] = w.wave ?? [];
  const later = rest.find((r) => r.t_drop !== null && f1?.t_drop !== null && r.t_drop > f1.t_drop);
  check("what-if horizon extends to 20 s", w.err === "" && w.steps === 10 + 1 + 200, `(${w.err || `${w.steps} steps`})`);
  check("IDM what-if: the first follower slows after the brake", f1 && f1.vmin < f1.v0 - 2 && f1.t_drop > 3, JSON.stringify(f1));
  check("IDM what-if: the slowdown reaches a vehicle further upstream later", !!later, `(${w.text.slice(0, 200)})`);
  await page.locator("#timespace").screenshot({ path: join(out, "whatif-timespace.png") });
  await page.locator("#chart").screenshot({ path: join(out, "vehicle-chart.png") });
  await page.screenshot({ path: join(out, "page.png"), fullPage: true });
  // Logged and simulated split (one camera): the first pane is the log, in the top half.
  await page.selectOption("#mode", "split");
  const top = await ex(`ex.screen_of(${w.id})`);
  const sceneH = await page.evaluate(() => document.getElementById("scene").clientHeight);
  check("split view: logged above simulated", top.length === 2 && top[1] < (sceneH - 44) / 2, JSON.stringify(top));
  await page.locator("#scene").screenshot({ path: join(out, "split.png") });
  await page.selectOption("#mode", "ghosts");
  await page.fill("#horizon", "8");

  // --- SMART: 32 rollouts over the pool (the benchmark), each worker with its own model
  await page.click("#showlog");
  const smart = await runTimed("smart", 32);
  const smartRow = await page.locator("#scores tbody tr", { hasText: /^smart/ }).first().locator("td").allTextContents().catch(() => []);
  const status = await page.locator("#status").textContent();
  check("SMART: 32 rollouts over the pool are scored", smart.err === "" && smartRow[1] === "32" && Number(smartRow[2]) > 0 && /in each of \d+ workers/.test(status), `(${smart.err || `realism ${smartRow[2]}, ${smart.ms?.toFixed(0)} ms, ${smart.workers} workers`}; ${status})`);
  // its joint scenes (one per seed), for the sampling checks below
  const jointScenes = async () => {
    const b64 = await page.evaluate(() => { const b = window.stopgo.lastRollouts; let s = ""; for (let i = 0; i < b.length; i += 0x8000) s += String.fromCharCode(...b.subarray(i, i + 0x8000)); return btoa(s); });
    return fields(Buffer.from(b64, "base64")).filter(([k]) => k === 2).map(([, b]) => b.toString("base64"));
  };
  const defaultScenes = await jointScenes();
  timing.smart_32_rollouts_ms = Math.round(smart.ms ?? -1);
  timing.smart_first_rollout_ms = Math.round(smart.first);
  timing.workers = smart.workers;
  timing.vehicles = counts[busiest];
  // the same checks as IDM's: the bundled SMART is fine-tuned to answer a braking leader
  const sw = await whatIf("smart");
  const [sf, ...srest] = sw.wave ?? [];
  const slater = srest.find((r) => r.t_drop !== null && sf?.t_drop !== null && r.t_drop > sf.t_drop);
  check("SMART what-if: the first follower slows by at least half its speed", sw.err === "" && sf && sf.vmin <= 0.5 * sf.v0 && sf.t_drop > 3, `(${sw.err || JSON.stringify(sf)})`);
  check("SMART what-if: the slowdown reaches a vehicle further upstream later", !!slater, `(${sw.err || sw.text.slice(0, 240)})`);
  timing.smart_whatif_first_follower_drop = sf ? Number((sf.v0 - sf.vmin).toFixed(2)) : null;

  // --- score table: best per column marked, components on request
  await page.click("#showlog");
  await page.fill("#horizon", "8");
  await runTimed("cv", 32);
  const table = await page.evaluate(() => {
    const rows = [...document.querySelectorAll("#scores tbody tr")];
    const cols = rows[0].children.length;
    const bestCols = new Set(); for (const r of rows) [...r.children].forEach((td, i) => { if (td.classList.contains("best")) bestCols.add(i); });
    const keys = rows.map((r) => `${r.children[0].textContent}|${r.children[1].textContent}`);
    return { n: rows.length, cols, best: [...bestCols].sort((a, b) => a - b), unique: new Set(keys).size === keys.length, compShown: getComputedStyle(document.querySelector("#scores th.comp")).display };
  });
  check("score table: one row per method × rollouts, best of each column marked", table.unique && table.n >= 3 && table.best.length === table.cols - 2, JSON.stringify(table));
  await page.check("#components");
  const comp = await page.evaluate(() => [...document.querySelectorAll("#scores tbody tr:first-child td.comp")].map((td) => [getComputedStyle(td).display, Number(td.textContent)]));
  check("per-component likelihoods on request", table.compShown === "none" && comp.length === 6 && comp.every(([d, v]) => d !== "none" && v >= 0 && v <= 1), JSON.stringify(comp));

  // --- SMART sampling: the inputs start at the model's stored sampling; Rust checks them;
  // other settings get a row of their own
  const samplingInputs = () => page.evaluate(() => ["top-k", "top-p", "temperature"].map((id) => document.getElementById(id).value));
  const stored = await page.evaluate(async () => (await (await fetch("assets/smart/config.json")).json()).sampling ?? null);
  const defaults = stored ? [stored.top_k, stored.top_p, stored.temperature].map(String) : ["5", "1", "1"];
  const shown = await samplingInputs();
  check("sampling inputs show the model's defaults (top-k, top-p, temperature)", JSON.stringify(shown) === JSON.stringify(defaults), `(${shown.join(" / ")}; model ${stored ? JSON.stringify(stored) : "stores none"})`);
  await page.click("#showlog");
  await page.fill("#horizon", "8");
  await page.selectOption("#method", "smart");
  const tableRows = () => page.evaluate(() => [...document.querySelectorAll("#scores tbody tr")].map((r) => [...r.children].map((td) => td.textContent)));
  const rowsBeforeBad = await tableRows(), jobBeforeBad = JSON.stringify(await page.evaluate(() => window.stopgo.lastJob));
  await page.fill("#top-k", "0");
  await page.click("#run");
  await page.waitForFunction(() => !document.getElementById("error").hidden, null, { timeout: 30000 }).catch(() => {});
  const kmsg = (await page.locator("#error").isVisible()) ? await page.locator("#error").textContent() : "";
  const ranNothing = JSON.stringify(await tableRows()) === JSON.stringify(rowsBeforeBad) && JSON.stringify(await page.evaluate(() => window.stopgo.lastJob)) === jobBeforeBad;
  check("top-k 0 shows Rust's range message and runs nothing", /invalid sampling: top-k must be at least 1/.test(kmsg) && ranNothing, `(${kmsg.slice(0, 120)})`);
  await page.fill("#top-k", "1");
  await page.fill("#temperature", "0.5");
  const want = [defaults[0] !== "1" ? "top_k=1" : "", defaults[2] !== "0.5" ? "temperature=0.5" : ""].filter(Boolean).join(",");
  const label = `smart@${want}`;
  const tuned = await runTimed("smart", 8);
  const tunedRow = (await tableRows()).find((r) => r[0] === label && r[1] === "8");
  const defaultRow = (await tableRows()).find((r) => r[0] === "smart" && r[1] === "32");
  const tunedScenes = await jointScenes();
  const distinct = (xs) => new Set(xs).size;
  // top-1 is greedy: every seed gives the same rollout, where top-5 gives one per seed
  const same = tunedScenes.filter((x) => x === tunedScenes[0]).length;
  check(`top-k 1, temperature 0.5: a row of its own (${label}), every seed rolls out alike`, tuned.err === "" && !!tunedRow && Number(tunedRow[2]) > 0 && !!defaultRow && tunedScenes.length === 8 && same >= 7 && distinct(defaultScenes.slice(0, 8)) === 8, `(${tuned.err || `realism ${tunedRow?.[2]} vs default ${defaultRow?.[2]}; ${same}/8 equal to the first, default ${distinct(defaultScenes.slice(0, 8))}/8 distinct`})`);
  timing.smart_top1_8_rollouts_ms = Math.round(tuned.ms ?? -1);
  for (const [id, v] of [["top-k", defaults[0]], ["top-p", defaults[1]], ["temperature", defaults[2]]]) await page.fill(`#${id}`, v);
  await page.selectOption("#method", "cv");

  // --- a WOSAC submission (the official test submission) scored on its scenario
  const womd = join(shared, "womd/motion_data_one_scenario.tfrecord"), sub = join(shared, "womd/test_submission.binproto");
  if (await exists(womd) && await exists(sub)) {
    const n0 = await ex("ex.count()");
    await page.setInputFiles("#file", womd);
    await page.waitForFunction((n) => window.stopgo.ex.count() > n, n0, { timeout: 60000 });
    await page.setInputFiles("#file", sub);
    await page.waitForFunction(() => [...document.querySelectorAll("#scores tbody tr")].some((r) => /\(file\)/.test(r.children[0].textContent)) || !document.getElementById("error").hidden, null, { timeout: 300000 });
    const err = (await page.locator("#error").isVisible()) ? await page.locator("#error").textContent() : "";
    const row = await page.locator("#scores tbody tr", { hasText: "(file)" }).first().locator("td").allTextContents().catch(() => []);
    const golden = JSON.parse(await readFile(join(shared, "womd/wosac_golden_2025.json"), "utf8"));
    const want = golden.challenge_2025_sim_agents.metametric;
    check("submission .binproto is shown and scored like the official package", err === "" && row[1] === "32" && Math.abs(Number(row[2]) - want) < 1e-3, `(${err || `realism ${row[2]} vs golden ${want}`})`);
    await page.locator("#stage").screenshot({ path: join(out, "womd-submission.png") });
    // The same rollouts as a TFRecord of ScenarioRollouts (what `stopgo rollout --out x.tfrecord` writes).
    const tf = join(out, "womd_rollouts.tfrecord");
    await writeFile(tf, Buffer.concat(fields(await readFile(sub)).filter(([k]) => k === 1).map(([, b]) => frame(b.subarray(b.length - varintLen(b)))))); 
    await page.setInputFiles("#file", tf);
    await page.waitForFunction(() => [...document.querySelectorAll("#scores tbody tr")].some((r) => r.children[0].textContent === "womd_rollouts (file)") || !document.getElementById("error").hidden, null, { timeout: 300000 });
    const err2 = (await page.locator("#error").isVisible()) ? await page.locator("#error").textContent() : "";
    const row2 = await page.locator("#scores tbody tr", { hasText: "womd_rollouts (file)" }).first().locator("td").allTextContents().catch(() => []);
    check("submission as a TFRecord of ScenarioRollouts scores the same", err2 === "" && row2[2] === row[2], `(${err2 || `realism ${row2[2]}`})`);
  } else {
    const msg = `shared fixtures missing (${womd})`;
    if (process.env.CI === "true") check("submission fixture present", false, msg); else console.log(`skip submission: ${msg}`);
  }

  // --- bad input: error shown, previous scene kept
  await page.fill("#horizon", "99");
  await page.click("#run");
  await page.waitForFunction(() => !document.getElementById("error").hidden, null, { timeout: 30000 });
  const hmsg = await page.locator("#error").textContent();
  check("an out-of-range horizon is a message", /horizon 99 s: choose 1 to 60 s/.test(hmsg), `(${hmsg})`);
  await page.fill("#horizon", "8");
  const listBefore = await page.locator("#list-count").textContent();
  const bad = join(out, "corrupt.tfrecord");
  const sample = await readFile(join(dist, "assets/sample.tfrecord"));
  sample[Math.floor(sample.length / 2)] ^= 0xff;
  await writeFile(bad, sample);
  await page.setInputFiles("#file", bad);
  await page.waitForFunction(() => /corrupt\.tfrecord/.test(document.getElementById("error").textContent), null, { timeout: 30000 }).catch(() => {});
  const msg = await page.locator("#error").textContent();
  check("corrupt file shows an error", /corrupt\.tfrecord: record #\d+/.test(msg) && msg.includes("checksum"), `(${msg.slice(0, 120)})`);
  check("previous scenarios stay loaded", (await page.locator("#list-count").textContent()) === listBefore, listBefore);
  // A gzip file whose trailer says it unpacks to ~4 GiB is refused before it is copied into wasm.
  const bomb = join(out, "bomb.tfrecord.gz");
  const bombBytes = Buffer.alloc(64);
  bombBytes.set([0x1f, 0x8b, 0x08, 0x00]);
  bombBytes.writeUInt32LE(0xfffffff0, bombBytes.length - 4);
  await writeFile(bomb, bombBytes);
  await page.setInputFiles("#file", bomb);
  await page.waitForFunction(() => /bomb\.tfrecord\.gz/.test(document.getElementById("error").textContent), null, { timeout: 30000 }).catch(() => {});
  const bmsg = await page.locator("#error").textContent();
  check("a gzip that unpacks past the limit is refused before the copy", /unpacks to 4096 MiB, over the 1024 MiB limit/.test(bmsg), `(${bmsg.slice(0, 120)})`);
  check("previous scenarios stay loaded after the refusal", (await page.locator("#list-count").textContent()) === listBefore, listBefore);

  // --- a whole shard's worth of scenarios: list stays fast, sort and filter work
  const shard = join(out, "shard.tfrecord");
  await writeFile(shard, makeShard(await readFile(join(dist, "assets/sample.tfrecord")), 2000));
  const t1 = Date.now();
  await page.setInputFiles("#file", shard);
  await page.waitForFunction(() => window.stopgo.ex.count() > 2000, null, { timeout: 120000 });
  const big = { n: await ex("ex.count()"), ms: Date.now() - t1 };
  const drawn = await page.locator("#list tbody tr").count();
  const t2 = Date.now();
  await page.click('#list th[data-key="vehicles"]');
  const sortMs = Date.now() - t2;
  const vehSorted = await page.locator("#list tbody tr").evaluateAll((trs) => trs.map((tr) => Number(tr.children[1].textContent)));
  const vehMax = await page.evaluate(() => Math.max(...JSON.parse(window.stopgo.ex.list()).map((r) => r.vehicles)));
  await page.fill("#list-filter", "veh>=4 veh<=5 speed<40");
  const filtered = await page.locator("#list tbody tr").evaluateAll((trs) => trs.map((tr) => [Number(tr.children[1].textContent), Number(tr.children[2].textContent)]));
  const countText = await page.locator("#list-count").textContent();
  check("2,000 more scenarios load; the list draws ≤ 200 rows", big.n > 2000 && drawn === 200, `(${big.n} scenarios in ${big.ms} ms, ${drawn} rows drawn)`);
  check("list sorts by vehicles (descending) quickly", sortMs < 1500 && vehSorted.every((v, i) => i === 0 || vehSorted[i - 1] >= v) && vehSorted[0] === vehMax, `(${sortMs} ms, first ${vehSorted[0]})`);
  check("list filters by vehicles and mean speed", filtered.length > 0 && filtered.every(([v, sp]) => v >= 4 && v <= 5 && sp < 40), `(${countText})`);
  await workerErrors(page);
  check("no uncaught page or worker errors", errors.length === 0, errors.join("; "));

  // --- a high-DPI screen: canvases at 2 device pixels per CSS pixel
  const hi = await browser.newPage({ viewport: { width: 1200, height: 900 }, deviceScaleFactor: 2 });
  hi.on("pageerror", (e) => errors.push(`hi-dpi/ndarray page: ${e.message}`));
  await recordWorkerErrors(hi);
  await hi.goto(url);
  await hi.waitForFunction(() => document.getElementById("status").textContent.startsWith("ready"), null, { timeout: 60000 });
  const g2 = await hi.evaluate(() => { const c = document.getElementById("scene"); return { css: c.clientWidth, px: c.width, dpr: devicePixelRatio }; });
  check("device-pixel-ratio aware canvas", g2.dpr === 2 && g2.px === 2 * g2.css, JSON.stringify(g2));
  // The same page with SMART on burn-ndarray (?backend=ndarray).
  await hi.goto(url + "?backend=ndarray");
  await hi.waitForFunction(() => document.getElementById("status").textContent.startsWith("ready"), null, { timeout: 60000 });
  await hi.click("#sample");
  await hi.waitForFunction(() => document.querySelectorAll("#list tbody tr").length > 0, null, { timeout: 60000 });
  await hi.locator("#list tbody tr").nth(busiest).click();
  await hi.selectOption("#method", "smart");
  await hi.selectOption("#nroll", "1");
  await hi.click("#run");
  await hi.waitForFunction(() => document.querySelectorAll("#scores tbody tr").length > 0 || !document.getElementById("error").hidden, null, { timeout: 300000 });
  const ndRow = await hi.locator("#scores tbody tr").first().locator("td").allTextContents().catch(() => []);
  const ndStatus = await hi.locator("#status").textContent();
  check("SMART runs on burn-ndarray with ?backend=ndarray", ndRow[0] === "smart" && Number(ndRow[2]) > 0 && /ndarray/.test(ndStatus), `(${ndRow.join(" ")}; ${ndStatus})`);
  timing.smart_ndarray_1_rollout_ms = Number(ndRow[7]);
  await workerErrors(hi);
  check("no uncaught page or worker errors after the ndarray reload", errors.length === 0, errors.join("; "));
  await hi.close();

  // Benchmark baseline: the same 32 SMART rollouts in one worker (?workers=1).
  const one = await browser.newPage({ viewport: { width: 1400, height: 1200 } });
  await one.goto(url + "?workers=1");
  await one.waitForFunction(() => document.getElementById("status").textContent.startsWith("ready"), null, { timeout: 60000 });
  await one.click("#sample");
  await one.waitForFunction(() => document.querySelectorAll("#list tbody tr").length > 0, null, { timeout: 60000 });
  await one.locator("#list tbody tr").nth(busiest).click();
  await one.selectOption("#method", "smart");
  await one.selectOption("#nroll", "32");
  await one.click("#run");
  await one.waitForFunction(() => document.querySelectorAll("#scores tbody tr").length > 0 || !document.getElementById("error").hidden, null, { timeout: 600000 });
  const oneJob = await one.evaluate(() => window.stopgo.lastJob);
  check("SMART: 32 rollouts in a single worker (?workers=1, the baseline)", oneJob?.workers === 1, JSON.stringify(oneJob));
  timing.smart_32_rollouts_1_worker_ms = Math.round(oneJob?.ms ?? -1);
  await one.close();

  const gz = async (f) => gzipSync(await readFile(join(dist, f)), { level: 9 }).length;
  const download = { wasm_gz: await gz("pkg/stopgo-web_bg.wasm"), js_gz: await gz("pkg/stopgo-web.js"), page_gz: await gz("app.js") + await gz("worker.js") + await gz("smart.js") + await gz("index.html") + await gz("style.css"), model_gz: await gz("assets/smart/model.bpk"), vocab_gz: await gz("assets/smart/vocab.json") };
  Object.assign(timing, download, { total_download_gz: Object.values(download).reduce((a, b) => a + b, 0) });
  check("download ≤ 3 MB gzipped", timing.total_download_gz <= 3 * 1024 * 1024, `(${(timing.total_download_gz / 1048576).toFixed(2)} MB)`);
  }
  console.log(`timing ${JSON.stringify(timing)}`);
  const shots = process.env.E2E_SMOKE === "1" ? "fit-road.png zoom.png" : "fit-road.png zoom.png whatif-timespace.png vehicle-chart.png page.png womd-submission.png split.png";
  console.log(`screenshots in ${out}: ${shots}`);
} finally {
  await browser.close();
  closeServer();
}
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
