// End-to-end: the trunk/wasm-bindgen-built page on localhost, driven in Debian's Chromium.
// Open → load the bundled sample → run 32 IDM rollouts in the worker → read the scores from the
// DOM → screenshot a non-empty canvas → load a corrupt file: error shown, previous scene kept.
// Usage: node explorer.test.mjs [DIST_DIR] (default ../../web/dist); prints "N passed, N failed".
import { chromium } from "playwright-core";
import { createServer } from "node:http";
import { readFile, writeFile, mkdtemp } from "node:fs/promises";
import { join, extname, resolve } from "node:path";
import { tmpdir } from "node:os";
import { gzipSync } from "node:zlib";

const dist = resolve(process.argv[2] ?? new URL("../../web/dist", import.meta.url).pathname);
const types = { ".html": "text/html", ".js": "text/javascript", ".wasm": "application/wasm", ".css": "text/css", ".json": "application/json" };
const server = createServer(async (req, res) => {
  const path = join(dist, decodeURIComponent(new URL(req.url, "http://x").pathname).replace(/\/$/, "/index.html"));
  try {
    const body = await readFile(path);
    res.writeHead(200, { "content-type": types[extname(path)] ?? "application/octet-stream" });
    res.end(body);
  } catch { res.writeHead(404); res.end(); }
});
await new Promise((r) => server.listen(0, "127.0.0.1", r));
const url = `http://127.0.0.1:${server.address().port}/`;

let passed = 0, failed = 0;
function check(name, ok, detail = "") {
  if (ok) { passed++; console.log(`ok   ${name} ${detail}`); } else { failed++; console.log(`FAIL ${name} ${detail}`); }
}

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  args: ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"],
});
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1100 } });
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  // uncaught errors inside the worker reach only its Worker object: record them there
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
  const workerErrors = async () => errors.push(...(await page.evaluate(() => window.__workerErrors)).map((m) => `worker: ${m}`));
  await page.goto(url);
  await page.waitForFunction(() => document.getElementById("status").textContent.startsWith("ready"), null, { timeout: 60000 });
  const readyText = await page.locator("#status").textContent();
  check("page loads the wasm module", readyText.startsWith("ready") && errors.length === 0, `(${readyText}${errors.length ? `; ${errors.join("; ")}` : ""})`);

  await page.click("#sample");
  await page.waitForFunction(() => document.querySelectorAll("#list tbody tr").length > 0, null, { timeout: 60000 });
  const rows = await page.locator("#list tbody tr").count();
  check("bundled sample lists scenarios", rows > 0, `(${rows})`);

  await page.selectOption("#method", "idm");
  await page.selectOption("#nroll", "32");
  const t0 = Date.now();
  await page.click("#run");
  await page.waitForFunction(() => document.querySelectorAll("#scores tbody tr").length > 0, null, { timeout: 300000 });
  const ms = Date.now() - t0;
  const cells = await page.locator("#scores tbody tr").first().locator("td").allTextContents();
  const realism = Number(cells[2]);
  check("IDM scores appear in the DOM", cells[0] === "idm" && cells[1] === "32" && realism > 0 && realism <= 1, `(realism ${cells[2]}, minADE ${cells[6]}, ${ms} ms)`);

  // Benchmark: one 8 s rollout of the sample scenario closest to 32 vehicles (the larger on a
  // tie) with the bundled SMART and with IDM; the ms column is the worker's rollout time (model
  // load excluded).
  const counts = (await page.locator("#list tbody tr").evaluateAll((trs) => trs.map((tr) => Number(tr.children[1].textContent))));
  const gap = (c) => Math.abs(c - 32) - c / 1000;
  const busiest = counts.reduce((best, c, i) => (gap(c) < gap(counts[best]) ? i : best), 0);
  await page.locator("#list tbody tr").nth(busiest).click();
  const runOne = async (method) => {
    const n = await page.locator("#scores tbody tr").count();
    await page.selectOption("#method", method);
    await page.selectOption("#nroll", "1");
    await page.click("#run");
    await page.waitForFunction((k) => document.querySelectorAll("#scores tbody tr").length > k || !document.getElementById("error").hidden, n, { timeout: 300000 });
    const err = await page.locator("#error").isVisible() ? await page.locator("#error").textContent() : "";
    const row = await page.locator("#scores tbody tr").nth(n).locator("td").allTextContents().catch(() => []);
    return { err, row };
  };
  const smart = await runOne("smart");
  const smartOk = smart.err === "" && smart.row[0] === "smart" && Number(smart.row[2]) > 0 && Number(smart.row[2]) <= 1;
  check("SMART rollout runs in the page and is scored", smartOk, `(${smart.err || `realism ${smart.row[2]}, ${smart.row[7]} ms, ${counts[busiest]} vehicles`})`);
  const idm1 = await runOne("idm");
  const gz = async (f) => gzipSync(await readFile(join(dist, f)), { level: 9 }).length;
  const download = { wasm_gz: await gz("pkg/stopgo_web_bg.wasm"), js_gz: await gz("pkg/stopgo_web.js"), model_gz: await gz("assets/smart/model.bpk"), vocab_gz: await gz("assets/smart/vocab.json") };

  const distinct = await page.evaluate(() => {
    const c = document.getElementById("scene");
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    const seen = new Set();
    for (let i = 0; i < d.length; i += 4 * 97) seen.add((d[i] << 16) | (d[i + 1] << 8) | d[i + 2]);
    return seen.size;
  });
  const shots = await mkdtemp(join(tmpdir(), "stopgo-e2e-"));
  await page.locator("#scene").screenshot({ path: join(shots, "scene.png") });
  check("canvas is not empty", distinct > 3, `(${distinct} colours; ${join(shots, "scene.png")})`);

  const before = await page.locator("#list tbody tr").count();
  const bad = join(shots, "corrupt.tfrecord");
  const sample = await readFile(join(dist, "assets/sample.tfrecord"));
  sample[Math.floor(sample.length / 2)] ^= 0xff;
  await writeFile(bad, sample);
  await page.setInputFiles("#file", bad);
  await page.waitForFunction(() => !document.getElementById("error").hidden, null, { timeout: 30000 });
  const msg = await page.locator("#error").textContent();
  const after = await page.locator("#list tbody tr").count();
  check("corrupt file shows an error", /corrupt\.tfrecord: record #\d+/.test(msg) && msg.includes("checksum"), `(${msg.slice(0, 120)})`);
  check("previous scene stays loaded", after === before, `(${before} → ${after})`);
  await workerErrors();
  check("no uncaught page or worker errors", errors.length === 0, errors.join("; "));

  // The same SMART rollout on burn-ndarray (?backend=ndarray), the design card's backend.
  await page.goto(url + "?backend=ndarray");
  await page.waitForFunction(() => document.getElementById("status").textContent.startsWith("ready"), null, { timeout: 60000 });
  await page.click("#sample");
  await page.waitForFunction(() => document.querySelectorAll("#list tbody tr").length > 0, null, { timeout: 60000 });
  await page.locator("#list tbody tr").nth(busiest).click();
  const nd = await runOne("smart");
  const status = await page.locator("#status").textContent();
  check("SMART runs on burn-ndarray with ?backend=ndarray", nd.err === "" && nd.row[0] === "smart" && Number(nd.row[2]) > 0 && /ndarray/.test(status), `(${nd.err || `realism ${nd.row[2]}, ${nd.row[7]} ms; ${status}`})`);
  await workerErrors();
  check("no uncaught page or worker errors after the ndarray reload", errors.length === 0, errors.join("; "));
  const timing = JSON.stringify({
    idm_32_rollouts_ms: ms, vehicles: counts[busiest], smart_1_rollout_ms: Number(smart.row[7]), smart_ndarray_1_rollout_ms: Number(nd.row[7]), idm_1_rollout_ms: Number(idm1.row[7]),
    ...download, total_download_gz: Object.values(download).reduce((a, b) => a + b, 0),
  });
  console.log(`timing ${timing}`);
} finally {
  await browser.close();
  server.close();
}
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
