// Loads the bundled SMART model (assets/smart/: config.json, vocab.json, model.bpk from
// `stopgo export`) into a wasm instance once; shared by the worker and the page fallback.
let loading = null;

// CPU backend for SMART: `?backend=ndarray` (burn-ndarray, the design card's choice) or
// `?backend=flex`; empty = the build's default, burn-flex (about 2x faster here).
export function smartBackend() {
  return new URLSearchParams(self.location.search).get("backend") ?? "";
}

export function ensureSmart(wasm, base = "assets/smart/") {
  if (wasm.smartLoaded()) return Promise.resolve(null);
  if (!loading) {
    const get = async (file, kind) => {
      const r = await fetch(base + file);
      if (!r.ok) throw new Error(`SMART model: ${base}${file}: HTTP ${r.status} (export one with \`stopgo export --out web/assets/smart --half\`)`);
      return kind === "bytes" ? new Uint8Array(await r.arrayBuffer()) : await r.text();
    };
    loading = Promise.all([get("config.json"), get("vocab.json"), get("model.bpk", "bytes")])
      .then(([config, vocab, model]) => JSON.parse(wasm.loadSmart(config, vocab, model, smartBackend())))
      .catch((e) => { loading = null; throw e; });
  }
  return loading;
}
