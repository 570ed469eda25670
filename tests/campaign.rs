//! The test campaign of data/campaign, one test per device file: each runs its file and checks
//! what a propulsion engineer expects of that test, against the file it differs from by one
//! condition (hot and cold against ambient, one initiator against two, the large tank against
//! the small one, the heavier ejected load against the deployment pack, Mars against the
//! ground), and against the analytic limits that apply (the closed vessel's energy balance, the
//! pack's apex in flight with quadratic drag).
//!
//! A file's name says what it is (`closed-bomb-pdd2-cold-1-initiator.json`); [`Case::parse`]
//! reads it and every test first checks that the file holds what its name says.

use std::path::{Path, PathBuf};
use std::process::Command;

use pddsim::config::{Device, DeviceConfig, TestKind};
use pddsim::model::events::EventKind;
use pddsim::model::simulate::RunOutcome;
use pddsim::model::{simulate, Formulation, RunOptions, RunResult};
use pddsim::physics::gas::RU_J_MOL_K;

/// Generous: every run here takes well under a second; the limit turns a hang into a failure.
const WALL_CLOCK_LIMIT_S: f64 = 60.0;

/// The conditioning temperatures the names stand for, °C (data/campaign/README.md: the thesis'
/// ambient 21 °C; hot and cold are the chosen qualification temperatures).
const AMBIENT_C: f64 = 21.0;
const HOT_C: f64 = 70.0;
const COLD_C: f64 = -40.0;
/// The assembly temperature of every file: the gas generator is sealed at 21 °C (Table 14).
const ASSEMBLY_C: f64 = 21.0;

fn campaign_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join("campaign")
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Tank {
    Pdd1,
    Pdd2,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    ClosedBomb(Tank),
    Deployment,
    Ejection,
    Flight,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Conditioning {
    Ambient,
    Hot,
    Cold,
}

impl Conditioning {
    fn word(self) -> &'static str {
        match self {
            Conditioning::Ambient => "ambient",
            Conditioning::Hot => "hot",
            Conditioning::Cold => "cold",
        }
    }
    fn celsius(self) -> f64 {
        match self {
            Conditioning::Ambient => AMBIENT_C,
            Conditioning::Hot => HOT_C,
            Conditioning::Cold => COLD_C,
        }
    }
}

/// What a file's name says it is.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Case {
    kind: Kind,
    /// None for the Mars flight (its temperature is Mars').
    conditioning: Option<Conditioning>,
    initiators: u8,
}

impl Case {
    fn parse(file: &str) -> Case {
        if file == "flight-mars.json" {
            return Case { kind: Kind::Flight, conditioning: None, initiators: 2 };
        }
        let stem = file.strip_suffix(".json").unwrap_or_else(|| panic!("{file}: not a .json file"));
        let (stem, initiators) = if let Some(s) = stem.strip_suffix("-2-initiators") {
            (s, 2)
        } else if let Some(s) = stem.strip_suffix("-1-initiator") {
            (s, 1)
        } else {
            panic!("{file}: the name ends in neither -2-initiators nor -1-initiator");
        };
        let (stem, conditioning) = [Conditioning::Ambient, Conditioning::Hot, Conditioning::Cold]
            .into_iter()
            .find_map(|c| stem.strip_suffix(&format!("-{}", c.word())).map(|s| (s, c)))
            .unwrap_or_else(|| panic!("{file}: no conditioning (ambient, hot, cold) in the name"));
        let kind = match stem {
            "closed-bomb-pdd1" => Kind::ClosedBomb(Tank::Pdd1),
            "closed-bomb-pdd2" => Kind::ClosedBomb(Tank::Pdd2),
            "deployment" => Kind::Deployment,
            "ejection" => Kind::Ejection,
            _ => panic!("{file}: unknown test `{stem}`"),
        };
        Case { kind, conditioning: Some(conditioning), initiators }
    }

    fn file(&self) -> String {
        let kind = match self.kind {
            Kind::ClosedBomb(Tank::Pdd1) => "closed-bomb-pdd1",
            Kind::ClosedBomb(Tank::Pdd2) => "closed-bomb-pdd2",
            Kind::Deployment => "deployment",
            Kind::Ejection => "ejection",
            Kind::Flight => return "flight-mars.json".to_string(),
        };
        let n =
            if self.initiators == 1 { "1-initiator".to_string() } else { format!("{}-initiators", self.initiators) };
        format!("{kind}-{}-{n}.json", self.conditioning.map_or("", Conditioning::word))
    }

    fn with(self, change: impl FnOnce(&mut Case)) -> Case {
        let mut c = self;
        change(&mut c);
        c
    }
}

fn celsius_to_kelvin(c: f64) -> f64 {
    (c * 100.0 + 27_315.0) / 100.0
}

fn load(file: &str) -> DeviceConfig {
    DeviceConfig::from_file(campaign_dir().join(file)).unwrap_or_else(|e| panic!("{e}"))
}

fn options(cfg: &DeviceConfig, change: impl FnOnce(&mut RunOptions)) -> RunOptions {
    let rtol = cfg.get("numerics.rtol").unwrap();
    let mut o = RunOptions::new(Formulation::Ida, rtol);
    o.record = false;
    o.time_limit_s = Some(WALL_CLOCK_LIMIT_S);
    change(&mut o);
    o
}

fn run_config(cfg: &DeviceConfig, change: impl FnOnce(&mut RunOptions)) -> RunResult {
    let device = Device::from_config(cfg).unwrap_or_else(|e| panic!("{e}"));
    let o = options(cfg, change);
    let r = simulate(&device, &o).unwrap_or_else(|e| panic!("{}: run failed: {e}", cfg.source_name()));
    assert!(
        r.balances_within_bound(),
        "{}: mass residual {:e}, energy residual {:e}, bound {:e}",
        cfg.source_name(),
        r.summary.mass_residual,
        r.summary.energy_residual,
        r.balance_bound()
    );
    r
}

fn run(case: &Case) -> RunResult {
    run_config(&load(&case.file()), |_| {})
}

fn names(r: &RunResult) -> Vec<String> {
    r.events.iter().map(|e| format!("{:.6} ms {}", e.time_s * 1e3, e.name())).collect()
}

fn time_of(r: &RunResult, kind: EventKind) -> f64 {
    r.event_time(kind).unwrap_or_else(|| panic!("no {} in {:#?}", kind.name(), names(r)))
}

/// The file holds what its name says.
fn check_name(file: &str, case: &Case, cfg: &DeviceConfig) {
    assert_eq!(cfg.name(), file.trim_end_matches(".json"), "{file}: name");
    let kind = match case.kind {
        Kind::ClosedBomb(_) => TestKind::ClosedBomb,
        Kind::Deployment => TestKind::Deployment,
        Kind::Ejection => TestKind::Ejection,
        Kind::Flight => TestKind::Flight,
    };
    assert_eq!(cfg.test_kind(), kind, "{file}");
    assert_eq!(cfg.get("gas_generator.initiators.n_init").unwrap(), f64::from(case.initiators), "{file}");
    assert_eq!(cfg.get("environment.assembly.T_as").unwrap(), celsius_to_kelvin(ASSEMBLY_C), "{file}: sealed at 21 C");
    if let Some(c) = case.conditioning {
        assert_eq!(cfg.get("environment.operation.T_op").unwrap(), celsius_to_kelvin(c.celsius()), "{file}");
        assert_eq!(cfg.get("environment.operation.P_op").unwrap(), 101_325.0, "{file}: a ground test");
    }
    let reference = DeviceConfig::reference();
    // Every parameter the name does not speak of is the reference device's.
    let named: &[&str] = match case.kind {
        Kind::ClosedBomb(_) => &["test.closed_bomb.V_tank", "test.closed_bomb.A_tank"],
        Kind::Ejection => &["mortar.pack.m_pack"],
        Kind::Deployment => &[],
        Kind::Flight => &[
            "environment.operation.P_op",
            "environment.air.M_air",
            "environment.air.gamma_air",
            "environment.gravity.g",
            "environment.gravity.flight_path_angle",
        ],
    };
    for s in reference.paths() {
        if named.contains(&s.path)
            || s.path == "gas_generator.initiators.n_init"
            || s.path == "environment.operation.T_op"
        {
            continue;
        }
        assert_eq!(cfg.get(s.path).unwrap(), reference.get(s.path).unwrap(), "{file}: {} is the reference's", s.path);
    }
    for s in cfg.paths() {
        let node = s.path.split('.').fold(cfg.as_value(), |v, seg| &v[seg]);
        for key in ["unit", "description", "source"] {
            assert!(node[key].as_str().is_some_and(|t| !t.is_empty()), "{file}: {}.{key}", s.path);
        }
    }
}

/// The thesis' events of a ground test in order, the run ended by E4, and the pack out of the
/// tube with a velocity.
fn check_ground_test(r: &RunResult) {
    assert_eq!(r.outcome, RunOutcome::Terminal(EventKind::VentComplete), "{:#?}", names(r));
    let e: Vec<f64> = (1..=4).map(|code| r.thesis_event_time(code).unwrap()).collect();
    assert!(e.windows(2).all(|w| w[0] < w[1]), "E1..E4 in order: {:#?}", names(r));
    assert!(time_of(r, EventKind::PackOut) < e[2], "the pack leaves before the stroke ends");
    assert!(r.summary.v_exit_m_s.is_some_and(|v| v > 0.0));
    assert!(r.event_time(EventKind::Ground).is_none() && r.event_time(EventKind::MaximumDistance).is_none());
}

/// The initial air of a closed bomb (kg): the gas generator's free volume at the assembly
/// density, the post-combustion chamber and the tank at the operation conditions (Table 14;
/// docs/model.md 3.5), with the covolume `b_air`.
fn initial_air_kg(cfg: &DeviceConfig) -> f64 {
    let g = |p: &str| cfg.get(p).unwrap();
    let r_air = RU_J_MOL_K / g("environment.air.M_air");
    let b_air = g("environment.air.b_air");
    let rho_as = g("environment.assembly.P_as")
        / (r_air * g("environment.assembly.T_as") + b_air * g("environment.assembly.P_as"));
    let free_cc =
        g("gas_generator.chamber.V_cc") - g("gas_generator.propellant.m_load") / g("gas_generator.propellant.rho_prop");
    let p_e = g("environment.operation.P_op");
    let rho_e = p_e / (r_air * g("environment.operation.T_op") + b_air * p_e);
    rho_as * free_cc + rho_e * (g("gas_generator.chamber.V_pcc") + g("test.closed_bomb.V_tank"))
}

/// The pressure of the closed vessel when everything is burnt, heat loss is off and the gas is
/// mixed ideally through the gas generator and the tank (Pa).
///
/// Derivation. The gas generator (with its post-combustion chamber) and the tank are rigid, so
/// with adiabatic walls the total internal energy changes only by the sources: the propellant
/// enters with c_v,p T_v per kg and the initiator gas with c_v,i T_i (docs/model.md 3.3), and
/// the air starts at the operation temperature T_e (conditioned at constant volume, 3.5):
///
///   U = m_a c_v,a T_e + m_load c_v,p T_v + n m_g c_v,i T_i.
///
/// Mixed ideally at one temperature T = U / sum(m_k c_v,k) in the whole volume
/// V = V_cc + V_pcc + V_tank (no solid left), the Noble-Abel mixture has
///
///   p = sum(m_k R_k) T / (V - sum(b_k m_k)).
///
/// When every species has the same ratio of specific heats gamma and the same covolume b, each
/// volume obeys p (V_j - b m_j) = (gamma - 1) U_j on its own, whatever its temperature and
/// composition, so the sum over the two volumes at one common pressure gives the same p with
/// (gamma - 1) U = m_a R_a T_e + m_load R_p T_v + n m_g R_i T_i: then the result is exact for
/// the model's unmixed gas generator and tank too, once their pressures are equal.
fn closed_vessel_pressure_pa(cfg: &DeviceConfig) -> f64 {
    let g = |p: &str| cfg.get(p).unwrap();
    let species = |m_kg: f64, molar: &str, gamma: &str, b: &str, t_k: f64| {
        let r = RU_J_MOL_K / g(molar);
        (m_kg, r, r / (g(gamma) - 1.0), g(b), t_k)
    };
    let n_init = g("gas_generator.initiators.n_init");
    let gases = [
        species(
            initial_air_kg(cfg),
            "environment.air.M_air",
            "environment.air.gamma_air",
            "environment.air.b_air",
            g("environment.operation.T_op"),
        ),
        species(
            g("gas_generator.propellant.m_load"),
            "gas_generator.propellant.M_prop",
            "gas_generator.propellant.gamma_prop",
            "gas_generator.propellant.b_prop",
            g("gas_generator.propellant.T_v"),
        ),
        species(
            n_init * g("gas_generator.initiators.m_init_gas"),
            "gas_generator.initiators.M_init",
            "gas_generator.initiators.gamma_init",
            "gas_generator.initiators.b_init",
            g("gas_generator.initiators.T_init"),
        ),
    ];
    let u: f64 = gases.iter().map(|&(m, _, cv, _, t)| m * cv * t).sum();
    let t = u / gases.iter().map(|&(m, _, cv, _, _)| m * cv).sum::<f64>();
    let volume = g("gas_generator.chamber.V_cc") + g("gas_generator.chamber.V_pcc") + g("test.closed_bomb.V_tank");
    gases.iter().map(|&(m, r, _, _, _)| m * r).sum::<f64>() * t
        / (volume - gases.iter().map(|&(m, _, _, b, _)| b * m).sum::<f64>())
}

/// The closed bomb of `cfg` with adiabatic walls and one gas: every species with the
/// propellant's gamma and covolume, so that [`closed_vessel_pressure_pa`] is exact.
fn adiabatic_one_gas(cfg: &DeviceConfig) -> DeviceConfig {
    let mut c = cfg.clone();
    let gamma = cfg.get("gas_generator.propellant.gamma_prop").unwrap();
    let b = cfg.get("gas_generator.propellant.b_prop").unwrap();
    for (path, v) in [
        ("environment.air.gamma_air", gamma),
        ("gas_generator.initiators.gamma_init", gamma),
        ("environment.air.b_air", b),
        ("gas_generator.initiators.b_init", b),
    ] {
        c.set(path, v).unwrap();
    }
    c.set_option("model.heat_loss", pddsim::config::OptionValue::Bool(false)).unwrap();
    c
}

fn check_closed_bomb(file: &str, case: &Case, cfg: &DeviceConfig) -> RunResult {
    // The curves only for the end: whether the gas generator has come down to the tank.
    let r = run_config(cfg, |o| {
        o.record = true;
        o.dt_output_s = 1e-3;
    });
    let p_gg = *r.steps.channel("p_gg").unwrap().last().unwrap();
    let p_tank = r.summary.p_pl_end_pa;
    // Every closed bomb ends by its terminal event: the gas generator within numerics.E4_tol of
    // the tank (docs/model.md §11), which it approaches only asymptotically once the walls are
    // as hot as the gas (the large tank's thin walls: data/campaign/README.md).
    assert_eq!(r.outcome, RunOutcome::Terminal(EventKind::TankSettled), "{file}: {:#?}", names(&r));
    let e4_tol = cfg.get("numerics.E4_tol").unwrap();
    assert!(((p_gg - p_tank) / p_tank - e4_tol).abs() <= 1e-9 * e4_tol, "{file}: {p_gg} Pa vs {p_tank} Pa at the end");
    assert!(time_of(&r, EventKind::BurstDisk) < time_of(&r, EventKind::GrainBurnout), "{file}: {:#?}", names(&r));
    assert!(
        (2..=4).all(|code| r.thesis_event_time(code).is_none()),
        "{file}: no pins, stroke or vent: {:#?}",
        names(&r)
    );
    // The tank peaks after the burnout's last gas has arrived, below the gas generator's peak,
    // and the heat to the walls keeps the end below the adiabatic closed vessel.
    assert!(r.summary.p_pl_max.value < r.summary.p_gg_max.value, "{file}");
    assert!(p_tank <= r.summary.p_pl_max.value, "{file}");
    let adiabatic = closed_vessel_pressure_pa(cfg);
    assert!(p_tank < adiabatic, "{file}: {p_tank} Pa against the adiabatic {adiabatic} Pa");
    assert!(p_tank > cfg.get("environment.operation.P_op").unwrap(), "{file}");

    // The exact limit: one gas, no heat loss (see closed_vessel_pressure_pa).
    let one_gas = adiabatic_one_gas(cfg);
    let exact = closed_vessel_pressure_pa(&one_gas);
    let a = run_config(&one_gas, |o| {
        o.record = true;
        o.dt_output_s = 1e-3;
    });
    assert_eq!(a.outcome, RunOutcome::Terminal(EventKind::TankSettled), "{file}, adiabatic: {:#?}", names(&a));
    let last = |channel: &str| *a.steps.channel(channel).unwrap().last().unwrap();
    let (p_gg_end, p_tank_end) = (last("p_gg"), a.summary.p_pl_end_pa);
    // The run ends with the gas generator E4_tol above the tank, not at one common pressure;
    // the closed vessel's limit still holds exactly at that state. With one gas (one gamma, one
    // covolume b) each volume obeys p_j (V_j - b m_j) = (gamma - 1) U_j, and the walls are
    // adiabatic, so the volumes' pressures weighted by their free volumes give the limit:
    // sum p_j (V_j - b m_j) = p_exact (V - b m), whatever the difference between them.
    let b = one_gas.get("gas_generator.propellant.b_prop").unwrap();
    let v_gg = one_gas.get("gas_generator.chamber.V_cc").unwrap() + one_gas.get("gas_generator.chamber.V_pcc").unwrap();
    let v_tank = one_gas.get("test.closed_bomb.V_tank").unwrap();
    let (m_gg, m_tank) = (last("m_gas_gg"), last("m_gas_pl"));
    let free = |v: f64, m: f64| v - b * m;
    let p_mixed = (p_gg_end * free(v_gg, m_gg) + p_tank_end * free(v_tank, m_tank)) / free(v_gg + v_tank, m_gg + m_tank);
    assert!(
        (p_mixed - exact).abs() <= 1e-10 * exact,
        "{file}, adiabatic, one gas: volume-weighted {p_mixed} Pa vs {exact} Pa (GG {p_gg_end} Pa, tank {p_tank_end} Pa)"
    );
    // And the two pressures bracket it, the gas generator E4_tol above the tank.
    assert!(p_tank_end < exact && exact < p_gg_end, "{file}: {p_tank_end} < {exact} < {p_gg_end} Pa");
    assert!(((p_gg_end - p_tank_end) / p_tank_end - e4_tol).abs() <= 1e-9 * e4_tol, "{file}: {p_gg_end} vs {p_tank_end} Pa");
    eprintln!(
        "{file}: adiabatic one gas: volume-weighted end {:e} from the limit, tank {:e}, GG {:e} (relative)",
        (p_mixed - exact) / exact,
        (p_tank_end - exact) / exact,
        (p_gg_end - exact) / exact
    );
    if case.kind == Kind::ClosedBomb(Tank::Pdd2) {
        let small = run(&case.with(|c| c.kind = Kind::ClosedBomb(Tank::Pdd1)));
        assert!(p_tank < small.summary.p_pl_end_pa, "{file}: the large tank ends lower than the small one");
        assert!(r.summary.p_pl_max.value < small.summary.p_pl_max.value, "{file}: and peaks lower");
    }
    r
}

/// The conditioning and the initiators against the file that differs from this one by that
/// alone: hot earlier than ambient earlier than cold, one initiator later than two.
fn check_against_neighbours(file: &str, case: &Case, r: &RunResult) {
    let events: &[EventKind] = match case.kind {
        Kind::ClosedBomb(_) => &[EventKind::BurstDisk, EventKind::GrainBurnout],
        _ => &[EventKind::BurstDisk, EventKind::ShearPins],
    };
    let compare = |other: &Case, earlier: bool, why: &str| {
        let o = run(other);
        for &kind in events {
            let (this, that) = (time_of(r, kind), time_of(&o, kind));
            let ok = if earlier { this < that } else { this > that };
            assert!(ok, "{file}: {} at {this} s, {} {that} s: {why}", kind.name(), other.file());
        }
    };
    match case.conditioning {
        Some(Conditioning::Hot) => {
            compare(&case.with(|c| c.conditioning = Some(Conditioning::Ambient)), true, "hot burns faster")
        }
        Some(Conditioning::Cold) => {
            compare(&case.with(|c| c.conditioning = Some(Conditioning::Ambient)), false, "cold burns slower")
        }
        _ => {}
    }
    if case.initiators == 1 {
        compare(&case.with(|c| c.initiators = 2), false, "one initiator pressurises the chamber more slowly");
    }
}

fn check_ejection(file: &str, case: &Case, cfg: &DeviceConfig, r: &RunResult) {
    let deployment_case = case.with(|c| c.kind = Kind::Deployment);
    let deployment_cfg = load(&deployment_case.file());
    let d = run(&deployment_case);
    assert!(cfg.get("mortar.pack.m_pack").unwrap() > deployment_cfg.get("mortar.pack.m_pack").unwrap(), "{file}");
    let (v, v_d) = (r.summary.v_exit_m_s.unwrap(), d.summary.v_exit_m_s.unwrap());
    assert!(v < v_d, "{file}: the heavier load leaves at {v} m/s, the pack at {v_d} m/s");
    assert!(time_of(r, EventKind::StrokeEnd) > time_of(&d, EventKind::StrokeEnd), "{file}: a slower stroke");
    // The sealed gas generator does not feel the pack before the burst disk opens.
    let (e1, e1_d) = (time_of(r, EventKind::BurstDisk), time_of(&d, EventKind::BurstDisk));
    assert!((e1 - e1_d).abs() <= 1e-7 * e1_d, "{file}: E1 {e1} s vs {e1_d} s");
}

/// The time the pack, free of the tube and the sabot, takes from velocity `v` (up the axis) to
/// its apex: decelerated by the axial weight g' = g cos(angle) and the lid's drag k v^2 with
/// k = rho_e C_D A_lid / (2 m), dv/dt = -(g' + k v^2) integrates to atan(v sqrt(k/g')) / sqrt(k g').
fn apex_time_s(cfg: &DeviceConfig, v: f64) -> f64 {
    let g = |p: &str| cfg.get(p).unwrap();
    let g_axial = g("environment.gravity.g") * g("environment.gravity.flight_path_angle").cos();
    let p_e = g("environment.operation.P_op");
    let rho_e = p_e / (RU_J_MOL_K / g("environment.air.M_air") * g("environment.operation.T_op"));
    let area = std::f64::consts::PI / 4.0 * g("mortar.lid.D_lid").powi(2);
    let k = rho_e * g("mortar.lid.Cd_lid") * area / (2.0 * (g("mortar.pack.m_pack") + g("mortar.lid.m_lid")));
    (v * (k / g_axial).sqrt()).atan() / (k * g_axial).sqrt()
}

fn check_flight(file: &str, cfg: &DeviceConfig, r: &RunResult) {
    assert_eq!(r.outcome, RunOutcome::Terminal(EventKind::VentComplete), "{file}: {:#?}", names(r));
    let e: Vec<f64> = (1..=4).map(|code| r.thesis_event_time(code).unwrap()).collect();
    assert!(e.windows(2).all(|w| w[0] < w[1]), "{file}: {:#?}", names(r));
    // E4 is the plenum back at ambient: at Mars' pressure, far below the ground test's.
    let p_op = cfg.get("environment.operation.P_op").unwrap();
    let tol = cfg.get("numerics.E4_tol").unwrap();
    let p_e4 = r.summary.p_pl_end_pa;
    assert!(p_e4 >= p_op && p_e4 <= p_op * (1.0 + tol) * (1.0 + 1e-9), "{file}: {p_e4} Pa at E4, ambient {p_op} Pa");
    let ground = run(&Case::parse("deployment-ambient-2-initiators.json"));
    assert!(p_e4 < ground.summary.p_pl_end_pa, "{file}: E4 plenum {p_e4} Pa vs {} Pa", ground.summary.p_pl_end_pa);
    // Cold propellant: a later burst than the ground test at 21 C.
    assert!(e[0] > ground.thesis_event_time(1).unwrap(), "{file}");

    // The flight: no ground, so no E6, and the apex E5 where the drag and the axial weight
    // stop the pack. Any recorded point after the sabot has dropped behind predicts it.
    let f = run_config(cfg, |o| {
        o.stop_at_e4 = false;
        o.t_end_s = Some(30.0);
        o.record = true;
    });
    assert!(matches!(f.outcome, RunOutcome::FlightToEndTime { .. }), "{file}: {:?}", f.outcome);
    assert!(f.event_time(EventKind::Ground).is_none(), "{file}: no ground in flight: {:#?}", names(&f));
    let e5 = time_of(&f, EventKind::MaximumDistance);
    let last_contact = f
        .events
        .iter()
        .filter(|ev| matches!(ev.kind, EventKind::Contact { .. }))
        .map(|ev| ev.time_s)
        .fold(0.0, f64::max);
    let v = f.grid.channel("v_pack").unwrap();
    let i = f.grid.time_s.iter().position(|&t| t > last_contact.max(e[3]) + 0.1).unwrap();
    let predicted = f.grid.time_s[i] + apex_time_s(cfg, v[i]);
    assert!((e5 - predicted).abs() <= 1e-9 * e5, "{file}: E5 at {e5} s, quadratic drag and weight give {predicted} s");
}

/// Runs one campaign file and checks it (see the module doc).
fn check_file(file: &str) {
    let case = Case::parse(file);
    assert_eq!(case.file(), file, "the name reads back");
    let cfg = load(file);
    check_name(file, &case, &cfg);
    let r = match case.kind {
        Kind::ClosedBomb(_) => check_closed_bomb(file, &case, &cfg),
        Kind::Flight => run_config(&cfg, |_| {}),
        Kind::Deployment | Kind::Ejection => {
            let r = run_config(&cfg, |_| {});
            check_ground_test(&r);
            r
        }
    };
    // Every shipped file finishes: `pdd run` exits 0 on it, not 5 (incomplete).
    assert!(r.outcome.complete(), "{file}: {:?}", r.outcome);
    match case.kind {
        Kind::Flight => check_flight(file, &cfg, &r),
        Kind::Ejection => {
            check_ejection(file, &case, &cfg, &r);
            check_against_neighbours(file, &case, &r);
        }
        _ => check_against_neighbours(file, &case, &r),
    }
}

/// One test per file, and the list of files to compare with the folder.
macro_rules! campaign {
    ($($test:ident => $file:literal,)*) => {
        const FILES: &[&str] = &[$($file),*];
        $(
            #[test]
            fn $test() {
                check_file($file);
            }
        )*
    };
}

campaign! {
    closed_bomb_pdd1_ambient_2_initiators => "closed-bomb-pdd1-ambient-2-initiators.json",
    closed_bomb_pdd1_ambient_1_initiator => "closed-bomb-pdd1-ambient-1-initiator.json",
    closed_bomb_pdd1_hot_2_initiators => "closed-bomb-pdd1-hot-2-initiators.json",
    closed_bomb_pdd1_hot_1_initiator => "closed-bomb-pdd1-hot-1-initiator.json",
    closed_bomb_pdd1_cold_2_initiators => "closed-bomb-pdd1-cold-2-initiators.json",
    closed_bomb_pdd1_cold_1_initiator => "closed-bomb-pdd1-cold-1-initiator.json",
    closed_bomb_pdd2_ambient_2_initiators => "closed-bomb-pdd2-ambient-2-initiators.json",
    closed_bomb_pdd2_ambient_1_initiator => "closed-bomb-pdd2-ambient-1-initiator.json",
    closed_bomb_pdd2_hot_2_initiators => "closed-bomb-pdd2-hot-2-initiators.json",
    closed_bomb_pdd2_hot_1_initiator => "closed-bomb-pdd2-hot-1-initiator.json",
    closed_bomb_pdd2_cold_2_initiators => "closed-bomb-pdd2-cold-2-initiators.json",
    closed_bomb_pdd2_cold_1_initiator => "closed-bomb-pdd2-cold-1-initiator.json",
    deployment_ambient_2_initiators => "deployment-ambient-2-initiators.json",
    deployment_ambient_1_initiator => "deployment-ambient-1-initiator.json",
    deployment_hot_2_initiators => "deployment-hot-2-initiators.json",
    deployment_hot_1_initiator => "deployment-hot-1-initiator.json",
    deployment_cold_2_initiators => "deployment-cold-2-initiators.json",
    deployment_cold_1_initiator => "deployment-cold-1-initiator.json",
    ejection_ambient_2_initiators => "ejection-ambient-2-initiators.json",
    ejection_ambient_1_initiator => "ejection-ambient-1-initiator.json",
    ejection_hot_2_initiators => "ejection-hot-2-initiators.json",
    ejection_hot_1_initiator => "ejection-hot-1-initiator.json",
    ejection_cold_2_initiators => "ejection-cold-2-initiators.json",
    ejection_cold_1_initiator => "ejection-cold-1-initiator.json",
    flight_mars => "flight-mars.json",
}

fn json_files(dir: &Path) -> Vec<String> {
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_file_of_the_folder_has_its_test() {
    let mut listed: Vec<String> = FILES.iter().map(|f| f.to_string()).collect();
    listed.sort();
    assert_eq!(json_files(&campaign_dir()), listed, "data/campaign and the list of tests/campaign.rs differ");
    // And the README's table names every file.
    let readme = std::fs::read_to_string(campaign_dir().join("README.md")).unwrap();
    for f in FILES {
        assert!(readme.contains(&format!("`{f}`")), "data/campaign/README.md does not list {f}");
    }
}

#[test]
fn build_script_makes_the_committed_files() {
    let out = std::env::temp_dir().join(format!("pdd-campaign-build-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let status = Command::new("bash")
        .arg(campaign_dir().join("build.sh"))
        .arg(&out)
        .env("PDD", env!("CARGO_BIN_EXE_pdd"))
        .status()
        .expect("bash runs");
    assert!(status.success(), "build.sh failed: {status}");
    assert_eq!(json_files(&out), json_files(&campaign_dir()), "build.sh makes exactly the committed files");
    for f in json_files(&out) {
        let built = std::fs::read_to_string(out.join(&f)).unwrap();
        let committed = std::fs::read_to_string(campaign_dir().join(&f)).unwrap();
        assert!(built == committed, "{f}: the committed file is not build.sh's output (run data/campaign/build.sh)");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn leaving_out_the_root_functions_of_events_that_cannot_happen_changes_no_result() {
    // The integrators get only the root functions of the events of the phase (ActiveEvents);
    // the others are constant and never cross, so every file of the campaign, with either
    // solver, must give the same metrics to the bit as with every root function registered
    // (compared through `{:?}`, which tells -0 from 0).
    let mut files: Vec<PathBuf> = std::fs::read_dir(campaign_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 25, "the campaign's device files");
    for path in &files {
        let cfg = DeviceConfig::from_file(path).unwrap_or_else(|e| panic!("{e}"));
        let device = Device::from_config(&cfg).unwrap_or_else(|e| panic!("{e}"));
        for formulation in [Formulation::Ida, Formulation::Cvode] {
            let metrics = |every: bool| {
                let o = options(&cfg, |o| {
                    o.formulation = formulation;
                    o.every_root_function = every;
                });
                let m = pddsim::model::simulate::simulate_metrics(&device, &o)
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                format!("{:?} {:?} {:?} {}", m.events, m.summary, m.outcome, m.stats.steps)
            };
            assert_eq!(metrics(false), metrics(true), "{} with {formulation:?}", path.display());
        }
    }
}
