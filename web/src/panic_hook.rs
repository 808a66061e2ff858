//! A Rust panic in the page or the worker: its message goes to the console and stays
//! readable through `lastPanic()`, instead of only "unreachable executed". Installed by the
//! entry points (`Explorer`, `SimRun`, `loadSmart`). A trap leaves the instance's state
//! untrustworthy, so the page (web/app.js) then starts a fresh instance with the files it had
//! loaded, and replaces a worker whose instance trapped (web/worker.js).

use std::sync::{Mutex, Once};
use wasm_bindgen::prelude::*;

static LAST: Mutex<Option<String>> = Mutex::new(None);

/// Installs the hook once per wasm instance.
pub fn install() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        std::panic::set_hook(Box::new(|info| {
            let msg = format!("stopgo panicked: {info}");
            #[cfg(target_arch = "wasm32")]
            web_sys::console::error_1(&JsValue::from_str(&msg));
            #[cfg(not(target_arch = "wasm32"))]
            eprintln!("{msg}");
            if let Ok(mut l) = LAST.lock() {
                *l = Some(msg);
            }
        }));
    });
}

/// The message of the last panic in this wasm instance (empty if none).
#[wasm_bindgen(js_name = lastPanic)]
pub fn last_panic() -> String {
    LAST.lock().ok().and_then(|l| l.clone()).unwrap_or_default()
}

#[cfg(all(test, not(target_arch = "wasm32")))]
mod tests {
    #[test]
    fn the_hook_records_the_message() {
        super::install();
        let r = std::panic::catch_unwind(|| panic!("boom {}", 42));
        assert!(r.is_err());
        assert!(
            super::last_panic().contains("boom 42"),
            "{}",
            super::last_panic()
        );
    }
}
