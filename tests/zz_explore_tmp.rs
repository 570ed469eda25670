use pddsim::io::config::Device;
use pddsim::model::{simulate, Formulation, RunOptions};
use std::time::Instant;
#[test]
fn explore() {
    let dev = Device::reference();
    for (f, rtol) in [(Formulation::Ida, 1e-10), (Formulation::Cvode, 1e-10), (Formulation::Ida, 1e-6)] {
        let mut o = RunOptions::new(f, rtol);
        o.t_end_s = Some(0.05);
        let t0 = Instant::now();
        let r = simulate(&dev, &o).unwrap();
        println!("{:?} {rtol}: {:.2}s steps {} reinit {}", f, t0.elapsed().as_secs_f64(), r.stats.steps, r.reinits);
        for e in &r.events { println!("  {:.12e} {}", e.time_s, e.name); }
        println!("  {:?}", r.summary);
    }
}
