//! The run directory's contract: the types live in the light `seebelow-records` crate (so tools
//! and plugin tests read runs without the runtime); this module re-exports them and adds the
//! JSON Schemas of every record file, including the runtime's own `location.json` and
//! `sweep-summary.json`.

pub use seebelow_records::*;

/// Every record file's JSON Schema, by file name (`<file>.schema.json`; CSV files by their row).
pub fn schemas() -> Vec<(&'static str, serde_json::Value)> {
    use schemars::schema_for;
    let v = |s: schemars::Schema| s.to_value();
    vec![
        ("events.jsonl", v(schema_for!(EventLine))),
        ("safety.jsonl", v(schema_for!(SafetyLine))),
        ("summary.json", v(schema_for!(TrialRecord))),
        (
            "location.json",
            v(schema_for!(crate::locate::LocationRecord)),
        ),
        ("timing.json", v(schema_for!(Timing))),
        ("provenance.json", v(schema_for!(Provenance))),
        ("palpations.csv", v(schema_for!(PalpationRow))),
        ("waypoints.csv", v(schema_for!(WaypointRow))),
        ("grid.csv", v(schema_for!(GridRow))),
        ("estimate.csv", v(schema_for!(EstimateRow))),
        ("estimates.csv", v(schema_for!(EstimateHistoryRow))),
        (
            "sweep-summary.json",
            v(schema_for!(crate::sweep::SweepSummary)),
        ),
    ]
}
