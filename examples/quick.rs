use pddsim::io::config::Device;
use pddsim::model::{simulate, Formulation, RunOptions};
fn main() {
    let dev = Device::reference();
    let f = if std::env::args().nth(1).as_deref() == Some("cvode") { Formulation::Cvode } else { Formulation::Ida };
    let rtol: f64 = std::env::args().nth(2).map(|s| s.parse().unwrap()).unwrap_or(1e-8);
    let mut o = RunOptions::new(f, rtol);
    o.t_end_s = Some(0.05);
    let t0 = std::time::Instant::now();
    let r = simulate(&dev, &o);
    match r {
        Ok(r) => {
            for e in &r.events { println!("{:>12.6e}  {}", e.time_s, e.name); }
            println!("{:?}", r.summary);
            println!("{:?} reinits {}", r.stats, r.reinits);
        }
        Err(e) => println!("ERR {e}"),
    }
    println!("wall {:?}", t0.elapsed());
}
