//! Scenario files: parsing and validation must return `Ok` or an error for any input, never
//! panic; an accepted scenario must print back (`to_toml`) to one that parses equal.
#![no_main]

use evsim::scenario::Scenario;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(scenario) = Scenario::from_toml_str(text) else { return };
    // Validation already ran: a scenario's horizon is a finite, non-empty interval.
    let (t0, t1) = scenario.horizon();
    assert!(t0.is_finite() && t1.is_finite() && t1 > t0, "horizon {t0}..{t1}");
    let again = Scenario::from_toml_str(&scenario.to_toml()).expect("printed scenario parses");
    assert_eq!(again, scenario, "to_toml round trip");
});
