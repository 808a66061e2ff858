// A static file server for a built explorer (web/dist) on a free local port; returns its URL
// and a close function. Shared by the page tests and the timing script.
// `overrides` (hostile.test.mjs): a Map from a URL path ("/assets/smart/model.bpk") to the
// bytes to serve there instead, or null for a 404; every response is then sent with
// `cache-control: no-store`, so a changed override is fetched afresh.
import { createServer } from "node:http";
import { readFile } from "node:fs/promises";
import { join, extname } from "node:path";

const types = { ".html": "text/html", ".js": "text/javascript", ".wasm": "application/wasm", ".css": "text/css", ".json": "application/json" };

export async function serve(dist, overrides = null) {
  const server = createServer(async (req, res) => {
    const urlPath = decodeURIComponent(new URL(req.url, "http://x").pathname);
    const path = join(dist, urlPath.replace(/\/$/, "/index.html"));
    const headers = { "content-type": types[extname(path)] ?? "application/octet-stream", ...(overrides ? { "cache-control": "no-store" } : {}) };
    try {
      if (overrides?.has(urlPath)) {
        const body = overrides.get(urlPath);
        if (body === null) { res.writeHead(404, headers); res.end(); return; }
        res.writeHead(200, headers);
        res.end(body);
        return;
      }
      const body = await readFile(path);
      res.writeHead(200, headers);
      res.end(body);
    } catch { res.writeHead(404); res.end(); }
  });
  await new Promise((r) => server.listen(0, "127.0.0.1", r));
  return { url: `http://127.0.0.1:${server.address().port}/`, close: () => server.close() };
}
