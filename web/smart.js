// Loads the bundled SMART model (assets/smart/: config.json, vocab.json, model.bpk from
// `stopgo export`, checked against its checksums.json) into a wasm instance once; shared by
// the worker and the page fallback. One load per wasm instance: the page replaces an
// instance after a Rust panic, and the new one loads the model again.
const loading = new WeakMap();

// CPU backend for SMART: `?backend=ndarray` (burn-ndarray, the design card's choice) or
// `?backend=flex`; empty = the build's default, burn-flex (about 2x faster here).
export function smartBackend() {
  return new URLSearchParams(self.location.search).get("backend") ?? "";
}

export function ensureSmart(wasm, base = "assets/smart/") {
  if (wasm.smartLoaded()) return Promise.resolve(null);
  if (!loading.has(wasm)) {
    const get = async (file, kind, optional = false) => {
      const r = await fetch(base + file);
      if (!r.ok && optional) return "";
      if (!r.ok) throw new Error(`SMART model: ${base}${file}: HTTP ${r.status} (export one with \`stopgo export --out web/assets/smart --half\`)`);
      return kind === "bytes" ? new Uint8Array(await r.arrayBuffer()) : await r.text();
    };
    const p = Promise.all([get("config.json"), get("vocab.json"), get("model.bpk", "bytes"), get("checksums.json", "text", true)])
      .then(([config, vocab, model, sums]) => {
        // an export from before checksums: loads, unchecked, with a warning
        if (!sums) console.warn(`SMART model: ${base}checksums.json missing: the model loads unchecked`);
        return JSON.parse(wasm.loadSmart(config, vocab, model, smartBackend(), sums));
      })
      .catch((e) => { loading.delete(wasm); throw e; });
    loading.set(wasm, p);
  }
  return loading.get(wasm);
}
