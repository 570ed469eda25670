use pddsim::io::config::Device;
use pddsim::model::simulate::trace_states;
use pddsim::model::{Formulation, RunOptions};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rtol: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(1e-8);
    let f = if args.get(2).map(|s| s == "cvode").unwrap_or(false) { Formulation::Cvode } else { Formulation::Ida };
    let d = Device::reference();
    let tr = trace_states(&d, &RunOptions::new(f, rtol)).unwrap();
    let mut prev = 0.0;
    for (k, p) in tr.iter().enumerate() {
        if k % 10 == 0 || p.time_s < 2e-5 { println!("{k} t={:.6e} h={:.3e} pgg={:.4e} Tgg={:.1}", p.time_s, p.time_s - prev, p.state[23], p.state[24]); }
        prev = p.time_s;
    }
}
