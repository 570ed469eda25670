//! The metrics-only run does its work without per-step heap allocation: what it allocates is
//! set up once and a little per event (the event record, a restart), never per solver step. Over
//! a tolerance ladder the steps triple while the allocations stay put.

mod common;

use common::counting_alloc::{allocations, CountingAllocator};
use pddsim::config::Device;
use pddsim::model::simulate::simulate_metrics;
use pddsim::model::{Formulation, RunOptions};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// (allocations, steps, events) of a metrics-only run.
fn counted_run(device: &Device, formulation: Formulation, rtol: f64) -> (usize, i64, usize) {
    let options = RunOptions::new(formulation, rtol);
    let before = allocations();
    let m = simulate_metrics(device, &options).expect("reference run");
    (allocations() - before, m.stats.steps, m.events.len())
}

#[test]
fn metrics_only_runs_allocate_per_event_not_per_step() {
    let device = Device::reference();
    for formulation in [Formulation::Ida, Formulation::Cvode] {
        let (a6, s6, e6) = counted_run(&device, formulation, 1e-6);
        let (a10, s10, e10) = counted_run(&device, formulation, 1e-10);
        eprintln!("{}: {a6} allocations in {s6} steps, {a10} in {s10} steps", formulation.name());
        assert_eq!(e6, e10, "the same events at both tolerances");
        assert!(s10 > 2 * s6, "the tighter run must take many more steps ({s6} vs {s10})");
        // Per-step allocation would add at least one per extra step (thousands here); the
        // margin allows for a restart more or less.
        assert!(
            a10 <= a6 + 8,
            "{}: allocations grow with the steps: {a6} in {s6} steps, {a10} in {s10}",
            formulation.name()
        );
        // And what there is stays a small multiple of the events.
        assert!(a10 < 200 + 40 * e10, "{}: {a10} allocations for {e10} events", formulation.name());
    }
}
