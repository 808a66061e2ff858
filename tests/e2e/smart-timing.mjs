// Times 32 SMART rollouts of the sample scenario closest to 32 vehicles for each
// (workers, chunk) pair given as arguments, e.g. `node smart-timing.mjs ../../web/dist 2:8 2:16 1:32`.
// Prints one `timing {...}` line per pair. Not a test: run it on an otherwise idle machine.
import { chromium } from "playwright-core";
import { serve } from "./serve.mjs";
import { join, resolve } from "node:path";

const here = new URL(".", import.meta.url).pathname;
const dist = resolve(process.argv[2] ?? join(here, "../../web/dist"));
const pairs = process.argv.slice(3).length ? process.argv.slice(3) : ["2:8", "2:16", "1:8", "1:32"];
const { url, close: closeServer } = await serve(dist);
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium", args: ["--no-sandbox"] });
for (const pair of pairs) {
  const [workers, chunk] = pair.split(":").map(Number);
  const page = await browser.newPage({ viewport: { width: 1400, height: 1200 } });
  await page.goto(`${url}?workers=${workers}&chunk=${chunk}`);
  await page.waitForFunction(() => document.getElementById("status").textContent.startsWith("ready"), null, { timeout: 60000 });
  await page.click("#sample");
  await page.waitForFunction(() => document.querySelectorAll("#list tbody tr").length > 0, null, { timeout: 60000 });
  const counts = await page.locator("#list tbody tr").evaluateAll((trs) => trs.map((tr) => Number(tr.children[1].textContent)));
  const gap = (c) => Math.abs(c - 32) - c / 1000;
  const busiest = counts.reduce((best, c, i) => (gap(c) < gap(counts[best]) ? i : best), 0);
  await page.locator("#list tbody tr").nth(busiest).click();
  await page.selectOption("#method", "smart");
  await page.selectOption("#nroll", "32");
  // the first run includes loading the model in each worker (as the page test's figure does)
  const ms = [];
  for (let run = 0; run < 2; run++) {
    await page.evaluate(() => { window.stopgo.clickedAt = performance.now(); document.getElementById("run").click(); });
    await page.waitForFunction(() => !document.getElementById("run").disabled, null, { timeout: 600000 });
    ms.push(await page.evaluate(() => ({ first: window.stopgo.firstRolloutAt - window.stopgo.clickedAt, ms: window.stopgo.lastJob?.ms, workers: window.stopgo.lastJob?.workers })));
  }
  console.log(`timing ${JSON.stringify({ workers, chunk, vehicles: counts[busiest], pool: ms[1].workers, cold_ms: Math.round(ms[0].ms), warm_ms: Math.round(ms[1].ms), warm_first_rollout_ms: Math.round(ms[1].first) })}`);
  await page.close();
}
await browser.close();
closeServer();
