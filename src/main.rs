//! `pdd`: the command-line front end of pddsim.
fn main() {
    println!("SUNDIALS {}", pddsim::solver::sundials_version());
}
