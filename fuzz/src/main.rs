//! One libFuzzer binary for every target of `superdense::fuzz::TARGETS`; the target is picked
//! by `SUPERDENSE_FUZZ_TARGET` (scripts/fuzz.sh sets it).
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use superdense::fuzz::{target, Target};

fn chosen() -> &'static Target {
    static T: OnceLock<&'static Target> = OnceLock::new();
    T.get_or_init(|| {
        let name = std::env::var("SUPERDENSE_FUZZ_TARGET").unwrap_or_default();
        match target(&name) {
            Some(t) => t,
            None => {
                let names: Vec<&str> = superdense::fuzz::TARGETS.iter().map(|t| t.name).collect();
                eprintln!(
                    "SUPERDENSE_FUZZ_TARGET must be one of: {} (got '{name}')",
                    names.join(", ")
                );
                std::process::exit(2);
            }
        }
    })
}

fuzz_target!(|data: &[u8]| {
    (chosen().run)(data);
});
