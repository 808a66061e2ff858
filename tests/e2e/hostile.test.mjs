// Hostile files in the page (issue 28 item 5): truncated, bit-flipped, oversized (a header
// declaring ≥ 200 MB) and random files loaded as scenario, submission and model, each
// generated here from seeded bytes and the page's own files (web/dist/assets, and a submission
// the page itself rolls out). Each must show a clear error naming what failed and the file,
// with no uncaught page or worker error, no tab crash and wasm memory staying bounded; then the
// page still loads the sample, rolls out (IDM and SMART) and scores, and a valid submission
// still scores.
// Scenario and submission files go through the page's file input (#file), as a user picks
// them. The page has no model picker: it fetches assets/smart/ (config.json, vocab.json,
// model.bpk, checksums.json) when SMART first runs, so a hostile model is served at that URL
// by the test server, both with the shipped checksums.json and without one (an export from
// before checksums, which loads unchecked), the second reaching the f16 decoder.
// Usage: node hostile.test.mjs [DIST_DIR] (default ../../web/dist); files written to
// $E2E_OUT/hostile (default tests/e2e/out/hostile); prints "N passed, N failed".
import { chromium } from "playwright-core";
import { serve } from "./serve.mjs";
import { readFile, writeFile, mkdir } from "node:fs/promises";
import { join, resolve } from "node:path";
import { gzipSync } from "node:zlib";

const t0 = Date.now();
const here = new URL(".", import.meta.url).pathname;
const dist = resolve(process.argv[2] ?? join(here, "../../web/dist"));
const out = join(resolve(process.env.E2E_OUT ?? join(here, "out")), "hostile");
await mkdir(out, { recursive: true });
const overrides = new Map();
const { url, close: closeServer } = await serve(dist, overrides);

let passed = 0, failed = 0;
function check(name, ok, detail = "") {
  if (ok) { passed++; console.log(`ok   ${name} ${detail}`); } else { failed++; console.log(`FAIL ${name} ${detail}`); }
}

// Seeded bytes (mulberry32): the same hostile files on every run.
function rng(seed) {
  let a = seed >>> 0;
  return () => { a = (a + 0x6d2b79f5) >>> 0; let t = a; t = Math.imul(t ^ (t >>> 15), t | 1); t ^= t + Math.imul(t ^ (t >>> 7), t | 61); return ((t ^ (t >>> 14)) >>> 0) / 2 ** 32; };
}
const R = rng(28_5);
const between = (lo, hi) => lo + Math.floor(R() * (hi - lo));
const randomBytes = (n) => Buffer.from(Array.from({ length: n }, () => between(0, 256)));
const truncate = (b) => b.subarray(0, between(Math.floor(b.length / 4), Math.floor((3 * b.length) / 4)));
// `flips` bits flipped at seeded positions in bytes [lo, hi) of a copy of `b`.
function flipBits(b, flips, lo = 0, hi = b.length) {
  const c = Buffer.from(b), at = [];
  for (let i = 0; i < flips; i++) { const p = between(lo, hi); c[p] ^= 1 << between(0, 8); at.push(p); }
  return { bytes: c, at };
}

// TFRecord framing (masked CRC32C), protobuf varints.
const CRC = new Uint32Array(256).map((_, n) => { let c = n; for (let k = 0; k < 8; k++) c = c & 1 ? 0x82f63b78 ^ (c >>> 1) : c >>> 1; return c >>> 0; });
const crc32c = (b) => { let c = ~0; for (const x of b) c = CRC[(c ^ x) & 0xff] ^ (c >>> 8); return ~c >>> 0; };
const masked = (b) => (((crc32c(b) >>> 15) | (crc32c(b) << 17)) + 0xa282ead8) >>> 0;
// A record header declaring `length` payload bytes (its length checksum right), then `payload`
// (shorter than declared if the caller likes) and its checksum.
function frame(payload, length = payload.length) {
  const head = Buffer.alloc(12), tail = Buffer.alloc(4);
  head.writeBigUInt64LE(BigInt(length)); head.writeUInt32LE(masked(head.subarray(0, 8)), 8);
  tail.writeUInt32LE(masked(payload));
  return Buffer.concat([head, payload, tail]);
}
const encVarint = (v) => { const o = []; do { o.push((v & 0x7f) | (v > 0x7f ? 0x80 : 0)); v = Math.floor(v / 128); } while (v > 0); return Buffer.from(o); };
const field = (k, bytes) => Buffer.concat([encVarint(k * 8 + 2), encVarint(bytes.length), bytes]);
const varint = (b, at) => { let v = 0, k = 0, x; do { x = b[at++]; v += (x & 0x7f) * 2 ** k; k += 7; } while (x & 0x80); return [v, at]; };
// Length-delimited fields of a message as [field number, start of its payload, end].
function fields(b, from = 0, to = b.length) {
  const out = [];
  for (let at = from; at < to;) {
    let tag; [tag, at] = varint(b, at);
    const wire = tag & 7;
    if (wire === 0) [, at] = varint(b, at); else if (wire === 1) at += 8; else if (wire === 5) at += 4;
    else if (wire === 2) { let n; [n, at] = varint(b, at); out.push([Math.floor(tag / 8), at, at + n]); at += n; } else throw new Error(`wire type ${wire}`);
  }
  return out;
}

const MiB = 2 ** 20, MEM_LIMIT = 512 * MiB;
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run", "--enable-precise-memory-info"],
});
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1100 } });
  const errors = [], crashes = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("crash", () => crashes.push("renderer crashed"));
  // uncaught errors inside a worker reach only its Worker object: record them there
  await page.addInitScript(() => {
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
  const uncaught = async () => [...errors, ...crashes, ...(await page.evaluate(() => window.__workerErrors || [])).map((m) => `worker: ${m}`)];
  await page.goto(url);
  await page.waitForFunction(() => document.getElementById("status").textContent.startsWith("ready"), null, { timeout: 60000 });

  const errorText = () => page.evaluate(() => { const e = document.getElementById("error"); return e.hidden ? "" : e.textContent; });
  // The test empties the error box before each file, so that the message read is this file's.
  const clearError = () => page.evaluate(() => { const e = document.getElementById("error"); e.textContent = ""; e.hidden = true; });
  const listCount = () => page.locator("#list-count").textContent();
  const scoreRows = () => page.evaluate(() => [...document.querySelectorAll("#scores tbody tr")].map((r) => [...r.children].map((td) => td.textContent)));
  const memory = () => page.evaluate(() => window.stopgo.testHooks.memory());
  const loadSample = async () => {
    const n = await page.evaluate(() => window.stopgo.ex.count());
    await page.click("#sample");
    await page.waitForFunction((n) => window.stopgo.ex.count() > n, n, { timeout: 60000 });
  };
  // Picks a file through #file; resolves when the page has either shown an error naming it,
  // or loaded it (its scenarios listed, or its submission scored: the status names it).
  const pick = async (name, bytes) => {
    const path = join(out, name);
    await writeFile(path, bytes);
    await clearError();
    const n = await page.evaluate(() => window.stopgo.ex.count());
    const t = Date.now();
    await page.setInputFiles("#file", path);
    await page.waitForFunction(([name, n]) => document.getElementById("error").textContent.includes(name) || document.getElementById("status").textContent.startsWith(`${name}:`) || window.stopgo.ex.count() > n, [name, n], { timeout: 60000 }).catch(() => {});
    return { msg: await errorText(), ms: Date.now() - t, status: await page.locator("#status").textContent() };
  };
  // Runs `method` (n rollouts) through the simulate button; resolves with the error shown (""
  // when the run was scored).
  const run = async (method, n) => {
    await clearError();
    await page.selectOption("#method", method);
    await page.selectOption("#nroll", String(n));
    await page.evaluate(() => { window.__jobBefore = window.stopgo.lastJob; document.getElementById("run").click(); });
    await page.waitForFunction(() => !document.getElementById("error").hidden || window.stopgo.lastJob !== window.__jobBefore, null, { timeout: 120000 });
    await page.waitForFunction(() => !document.getElementById("run").disabled, null, { timeout: 120000 });
    return errorText();
  };
  const short = (m) => (m.length > 170 ? `${m.slice(0, 170)}…` : m);

  // --- the valid sources: the sample, a scenario near 32 vehicles, a submission the page rolls out
  await loadSample();
  const counts = await page.locator("#list tbody tr").evaluateAll((trs) => trs.map((tr) => Number(tr.children[1].textContent)));
  const gap = (c) => Math.abs(c - 32) - c / 1000;
  const chosen = counts.reduce((best, c, i) => (gap(c) < gap(counts[best]) ? i : best), 0);
  await page.locator("#list tbody tr").nth(chosen).click();
  const scenarioId = await page.evaluate(() => window.stopgo.ex.scenario_id());
  const idmErr = await run("idm", 8);
  const rollouts = Buffer.from(await page.evaluate(() => { const b = window.stopgo.lastRollouts; let s = ""; for (let i = 0; i < b.length; i += 8192) s += String.fromCharCode(...b.subarray(i, i + 8192)); return btoa(s); }), "base64");
  // SimAgentsChallengeSubmission: scenario_rollouts (1), unique_method_name (4)
  const submission = Buffer.concat([field(1, rollouts), field(4, Buffer.from("hostile-idm"))]);
  const good = await pick("valid.binproto", submission);
  const goodRow = (await scoreRows()).find((r) => r[0] === "hostile-idm (file)");
  check("sources: IDM rolls out on the sample and its rollouts, as a .binproto, score as a submission", idmErr === "" && good.msg === "" && !!goodRow && Number(goodRow[2]) > 0, `(${scenarioId}; ${submission.length} B; ${idmErr || good.msg || `realism ${goodRow?.[2]}`})`);
  const mem0 = await memory();

  const sample = await readFile(join(dist, "assets/sample.tfrecord"));
  const model = await readFile(join(dist, "assets/smart/model.bpk"));
  const results = [];
  const expect = (kind, hostile, name, got, want, extra = true) => {
    const named = got.msg.includes(name);
    results.push({ kind, hostile, name, msg: got.msg });
    check(`${kind} ${hostile}: a clear error naming ${name}`, want.test(got.msg) && named && extra, `(${got.ms} ms: ${short(got.msg) || `no error; status ${short(got.status)}`})`);
  };

  // --- scenario files (the page's sample)
  const listBefore = await listCount();
  const scen = [
    ["truncated", "scenario-truncated.tfrecord", truncate(sample), /file ends inside/],
    ["bit-flipped", "scenario-flipped.tfrecord", flipBits(sample, 8).bytes, /checksum mismatch.*corrupt/],
    ["oversized: record length 300,000,000 (over the page's cap)", "scenario-huge-record.tfrecord", frame(randomBytes(1024), 300_000_000), /record length 300000000 bytes exceeds the limit/],
    ["oversized: record length 220,000,000 (under the cap) in a 1 KB file", "scenario-huge-short.tfrecord", frame(randomBytes(1024), 220_000_000), /file ends inside the payload \(1028 of 220000000 bytes\)/],
    ["oversized: a Scenario field declaring 300,000,000 bytes", "scenario-huge-field.tfrecord", frame(Buffer.concat([encVarint(2 * 8 + 2), encVarint(300_000_000), randomBytes(64)])), /Scenario\.tracks: .*the file is truncated or corrupt/],
    ["random", "scenario-random.tfrecord", randomBytes(4096), /length checksum mismatch.*corrupt/],
    ["gzip, truncated", "scenario-truncated.tfrecord.gz", truncate(gzipSync(sample)), /the gzip data is truncated or corrupt/],
    ["gzip, bit-flipped", "scenario-flipped.tfrecord.gz", (() => { const z = gzipSync(sample); return flipBits(z, 8, 10, z.length - 8).bytes; })(), /corrupt/],
  ];
  for (const [hostile, name, bytes, want] of scen) {
    const got = await pick(name, bytes);
    expect("scenario", hostile, name, got, want, (await listCount()) === listBefore);
  }
  check("scenario list unchanged after the hostile scenario files", (await listCount()) === listBefore, listBefore);

  // --- submission files (the .binproto the page rolled out above)
  const rowsBefore = JSON.stringify(await scoreRows());
  const flipped = flipBits(submission, 16);
  const sub = [
    ["truncated", "submission-truncated.binproto", truncate(submission), /not a SimAgentsChallengeSubmission .*the file is truncated or corrupt/],
    ["oversized: a ScenarioRollouts declaring 300,000,000 bytes", "submission-huge.binproto", Buffer.concat([encVarint(1 * 8 + 2), encVarint(300_000_000), rollouts.subarray(0, 4096)]), /not a SimAgentsChallengeSubmission .*the file is truncated or corrupt/],
    ["random", "submission-random.binproto", randomBytes(4096), /not a SimAgentsChallengeSubmission|holds no scenario rollouts/],
  ];
  for (const [hostile, name, bytes, want] of sub) {
    const got = await pick(name, bytes);
    expect("submission", hostile, name, got, want, JSON.stringify(await scoreRows()) === rowsBefore);
  }
  // Non-finite coordinates (a flip into a float's exponent): every center_x of the first
  // trajectory of each joint scene becomes NaN, the encoding's lengths unchanged.
  {
    const name = "submission-nan.binproto", nan = Buffer.from(submission);
    for (const [, a, b] of fields(nan).filter(([k]) => k === 1))
      for (const [, c, d] of fields(nan, a, b).filter(([k]) => k === 2)) {
        const [, e, f] = fields(nan, c, d).find(([k]) => k === 1);
        const [, g, h] = fields(nan, e, f).find(([k]) => k === 2);
        for (let i = g; i + 4 <= h; i += 4) nan.writeFloatLE(NaN, i);
      }
    const got = await pick(name, nan);
    expect("submission", "non-finite coordinates (NaN center_x)", name, got, /break the submission rules \(8 problems\):\s+- joint scene 0, object \d+: center_x\[0\] is NaN/, JSON.stringify(await scoreRows()) === rowsBefore);
  }
  // A .binproto has no checksum: a flipped float is still a valid submission. Flips that hit
  // the framing must be an error naming the file; ones that do not, a scored row.
  {
    const name = "submission-flipped.binproto";
    const got = await pick(name, flipped.bytes);
    const row = (await scoreRows()).find((r) => r[0] === "hostile-idm (file)");
    results.push({ kind: "submission", hostile: "bit-flipped", name, msg: got.msg || `loaded and scored (realism ${row?.[2]})` });
    const ok = got.msg ? got.msg.includes(name) : /submission-flipped\.binproto: 1 scenario\(s\) matched/.test(got.status) && Number(row?.[2]) >= 0;
    check("submission bit-flipped: an error naming the file, or (no checksum in a .binproto) scored", ok, `(${got.ms} ms, ${flipped.at.length} flips: ${short(got.msg) || `scored, realism ${row?.[2]}; ${short(got.status)}`})`);
  }
  const mem1 = await memory();

  // --- model files, served at assets/smart/ (the page fetches them when SMART first runs)
  const headerEnd = (() => { let at = 12; for (let i = 0; i < model.readUInt32LE(8); i++) at += 4 + 8 * model.readUInt32LE(at); return at; })();
  const hugeShape = Buffer.concat([Buffer.from("SGF16v2\0", "latin1"), Buffer.from([1, 0, 0, 0, 2, 0, 0, 0]), Buffer.from(new BigUint64Array([16384n, 16384n]).buffer), randomBytes(1024)]);
  const hugeCount = Buffer.concat([Buffer.from("SGF16v2\0", "latin1"), Buffer.from([0xff, 0xff, 0xff, 0xff]), model.subarray(12, headerEnd)]);
  const mod = [
    // with the shipped checksums.json: caught before decoding
    ["bit-flipped (checksums.json shipped)", true, flipBits(model, 8).bytes, /checksum mismatch.*damaged/],
    ["truncated (checksums.json shipped)", true, truncate(model), /checksum mismatch.*damaged/],
    // no checksums.json: the f16 decoder must refuse each
    ["truncated (no checksums.json)", false, truncate(model), /ends inside/],
    ["bit-flipped header (no checksums.json)", false, flipBits(model, 4, 8, headerEnd).bytes, /ends inside|left over|rank|shape|parameters|too large/],
    ["oversized: one 16384 × 16384 tensor (512 MiB of halves) in 1 KB (no checksums.json)", false, hugeShape, /ends inside the low bytes/],
    ["oversized: 4,294,967,295 tensors declared (no checksums.json)", false, hugeCount, /ends inside/],
    ["random (no checksums.json)", false, randomBytes(65536), /bad magic/],
  ];
  const rowsBeforeModel = JSON.stringify(await scoreRows());
  for (const [hostile, checked, bytes, want] of mod) {
    overrides.set("/assets/smart/model.bpk", bytes);
    if (checked) overrides.delete("/assets/smart/checksums.json"); else overrides.set("/assets/smart/checksums.json", null);
    const t = Date.now();
    const msg = await run("smart", 1);
    expect("model", hostile, "model.bpk", { msg, ms: Date.now() - t, status: await page.locator("#status").textContent() }, want, JSON.stringify(await scoreRows()) === rowsBeforeModel);
  }
  overrides.clear();
  const mem2 = await memory();
  const worst = (m) => Math.max(m.page, ...m.workers);
  // a plain file's declared lengths are checked against the file before any buffer is
  // reserved: the page's memory grows by far less than one 64 MiB read buffer
  check("wasm memory stays bounded (page and every worker < 512 MiB, the page's grows < 32 MiB) after the hostile files", [mem1, mem2].every((m) => m.page > 0 && m.workers.every((w) => w > 0) && worst(m) < MEM_LIMIT) && mem2.page - mem0.page < 32 * MiB && mem2.jsHeap < MEM_LIMIT, `(MiB before → after scenario/submission → after model: page ${[mem0, mem1, mem2].map((m) => (m.page / MiB).toFixed(0)).join(" → ")}, workers ${[mem0, mem1, mem2].map((m) => m.workers.map((w) => (w / MiB).toFixed(0)).join("/")).join(" → ")}, JS heap ${(mem2.jsHeap / MiB).toFixed(0)})`);
  let bad = await uncaught();
  check("no uncaught page or worker error, no crash, while loading hostile files", bad.length === 0, bad.join("; "));

  // --- afterwards the page still works: the sample, SMART and IDM rollouts scored, the submission
  await clearError();
  await loadSample();
  check("the sample loads again", (await errorText()) === "" && (await listCount()) !== listBefore, `(${await listCount()})`);
  await page.locator("#list tbody tr").nth(chosen).click();
  const smartErr = await run("smart", 8);
  const smartRow = (await scoreRows()).find((r) => r[0] === "smart" && r[1] === "8");
  check("SMART (the shipped model, served again) rolls out 8 and scores", smartErr === "" && Number(smartRow?.[2]) > 0, `(${smartErr || `realism ${smartRow[2]}`}; ${await page.locator("#status").textContent()})`);
  const idmErr2 = await run("idm", 8);
  const idmRow = (await scoreRows()).find((r) => r[0] === "idm" && r[1] === "8");
  check("IDM rolls out 8 and scores", idmErr2 === "" && Number(idmRow?.[2]) > 0, `(${idmErr2 || `realism ${idmRow[2]}`})`);
  const again = await pick("valid-again.binproto", Buffer.concat([field(1, rollouts), field(4, Buffer.from("hostile-idm-again"))]));
  const againRow = (await scoreRows()).find((r) => r[0] === "hostile-idm-again (file)");
  check("the valid submission scores again, as before", again.msg === "" && againRow?.[2] === goodRow?.[2], `(${again.msg || `realism ${againRow?.[2]} vs ${goodRow?.[2]}`})`);
  bad = await uncaught();
  check("no uncaught page or worker error, no crash, at the end", bad.length === 0 && !page.isClosed(), bad.join("; "));

  console.log("messages shown:");
  for (const r of results) console.log(`  ${r.kind} | ${r.hostile} | ${r.msg}`);
} finally {
  await browser.close();
  closeServer();
}
console.log(`hostile files: ${((Date.now() - t0) / 1000).toFixed(1)} s`);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
