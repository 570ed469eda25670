//! The key metrics of a firing, in one list: what the thesis' chapter 5 tabulates for its
//! scenarios (sections 5.1-5.3) and its sensitivity study (Tables 20-23), and what sweeps,
//! scenarios and sensitivities report. Each metric has a name, a unit and a way to read it from
//! a run's [`RunMetrics`]; a metric the run never reached (an event it missed, the exit
//! velocity of a closed bomb) reads as `None`.

use crate::model::events::EventKind;
use crate::model::simulate::{EventRecord, Peak, RunMetrics, RunResult, Summary};

/// One key metric of a firing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Metric {
    /// E1 burst disk open, s.
    E1,
    /// E2 shear pins break, s.
    E2,
    /// E3 vent start, s.
    E3,
    /// E4 vent complete, s.
    E4,
    /// Peak gas-generator pressure, Pa.
    PggMax,
    /// Peak plenum (closed bomb: tank) pressure, Pa.
    PplMax,
    /// Peak gas-generator gas temperature, K.
    TggMax,
    /// Peak plenum (closed bomb: tank) gas temperature, K.
    TplMax,
    /// Pack velocity as it leaves the tube, m/s.
    VExit,
    /// Peak reaction force, kinematic form (sum of m a of the ejected bodies), N.
    ForceMax,
    /// Peak reaction force, pressure form (what a load cell under the mount reads), N.
    ForcePressureMax,
}

/// Every metric, in the order the tables print them.
pub const ALL: [Metric; 11] = [
    Metric::E1,
    Metric::E2,
    Metric::E3,
    Metric::E4,
    Metric::PggMax,
    Metric::PplMax,
    Metric::TggMax,
    Metric::TplMax,
    Metric::VExit,
    Metric::ForceMax,
    Metric::ForcePressureMax,
];

impl Metric {
    /// Machine name (HDF5 dataset, JSON key).
    pub fn key(self) -> &'static str {
        match self {
            Metric::E1 => "t_e1_s",
            Metric::E2 => "t_e2_s",
            Metric::E3 => "t_e3_s",
            Metric::E4 => "t_e4_s",
            Metric::PggMax => "p_gg_max_pa",
            Metric::PplMax => "p_pl_max_pa",
            Metric::TggMax => "t_gg_max_k",
            Metric::TplMax => "t_pl_max_k",
            Metric::VExit => "v_exit_m_s",
            Metric::ForceMax => "force_max_n",
            Metric::ForcePressureMax => "force_pressure_max_n",
        }
    }

    /// Name a table prints.
    pub fn label(self) -> &'static str {
        match self {
            Metric::E1 => "E1 burst disk open",
            Metric::E2 => "E2 shear pins break",
            Metric::E3 => "E3 vent start",
            Metric::E4 => "E4 vent complete",
            Metric::PggMax => "peak GG pressure",
            Metric::PplMax => "peak plenum pressure",
            Metric::TggMax => "peak GG gas temperature",
            Metric::TplMax => "peak plenum gas temperature",
            Metric::VExit => "pack exit velocity",
            Metric::ForceMax => "peak reaction force",
            Metric::ForcePressureMax => "peak mount load",
        }
    }

    /// A table's column head: short, in the thesis' symbols.
    pub fn short_label(self) -> &'static str {
        match self {
            Metric::E1 => "E1",
            Metric::E2 => "E2",
            Metric::E3 => "E3",
            Metric::E4 => "E4",
            Metric::PggMax => "p_GG max",
            Metric::PplMax => "p_PL max",
            Metric::TggMax => "T_GG max",
            Metric::TplMax => "T_PL max",
            Metric::VExit => "v_exit",
            Metric::ForceMax => "F max",
            Metric::ForcePressureMax => "F_mount max",
        }
    }

    /// SI unit of [`Metric::value`].
    pub fn unit(self) -> &'static str {
        match self {
            Metric::E1 | Metric::E2 | Metric::E3 | Metric::E4 => "s",
            Metric::PggMax | Metric::PplMax => "Pa",
            Metric::TggMax | Metric::TplMax => "K",
            Metric::VExit => "m/s",
            Metric::ForceMax | Metric::ForcePressureMax => "N",
        }
    }

    /// The unit a table prints and the factor from SI to it.
    pub fn display_unit(self) -> (&'static str, f64) {
        match self {
            Metric::E1 | Metric::E2 | Metric::E3 | Metric::E4 => ("ms", 1e3),
            Metric::PggMax | Metric::PplMax => ("MPa", 1e-6),
            Metric::TggMax | Metric::TplMax => ("K", 1.0),
            Metric::VExit => ("m/s", 1.0),
            Metric::ForceMax | Metric::ForcePressureMax => ("kN", 1e-3),
        }
    }

    /// The event whose time the metric is, if it is one.
    pub fn event(self) -> Option<EventKind> {
        match self {
            Metric::E1 => Some(EventKind::BurstDisk),
            Metric::E2 => Some(EventKind::ShearPins),
            Metric::E3 => Some(EventKind::StrokeEnd),
            Metric::E4 => Some(EventKind::VentComplete),
            _ => None,
        }
    }

    /// Whether the metric exists in a closed bomb (no piston, pack or vent).
    pub fn in_closed_bomb(self) -> bool {
        matches!(self, Metric::E1 | Metric::PggMax | Metric::PplMax | Metric::TggMax | Metric::TplMax)
    }

    /// The metric of a run, `None` where the run never reached it or the test has no such
    /// quantity.
    pub fn value(self, run: &RunMetrics, closed_bomb: bool) -> Option<f64> {
        self.read_parts(&run.events, &run.summary, closed_bomb)
    }

    /// [`Metric::value`] of a run with its curves.
    pub fn of_result(self, run: &RunResult) -> Option<f64> {
        self.read_parts(&run.events, &run.summary, run.params.closed_bomb)
    }

    fn read_parts(self, events: &[EventRecord], s: &Summary, closed_bomb: bool) -> Option<f64> {
        if closed_bomb && !self.in_closed_bomb() {
            return None;
        }
        if let Some(kind) = self.event() {
            return events.iter().find(|e| e.kind == kind).map(|e| e.time_s);
        }
        let peak = |p: Peak| p.value.is_finite().then_some(p.value);
        match self {
            Metric::PggMax => peak(s.p_gg_max),
            Metric::PplMax => peak(s.p_pl_max),
            Metric::TggMax => peak(s.t_gg_max),
            Metric::TplMax => peak(s.t_pl_max),
            Metric::VExit => s.v_exit_m_s,
            Metric::ForceMax => peak(s.force_max),
            Metric::ForcePressureMax => peak(s.force_pressure_max),
            Metric::E1 | Metric::E2 | Metric::E3 | Metric::E4 => None,
        }
    }

    /// The metric named by its key or a short alias (`e1`, `p_gg_max`, ...).
    pub fn parse(name: &str) -> Option<Metric> {
        let n = name.trim().to_ascii_lowercase();
        ALL.into_iter().find(|m| {
            let key = m.key();
            n == key || n == key.rsplit_once('_').map_or(key, |(head, _)| head) || n == format!("{m:?}").to_lowercase()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Device, DeviceConfig};
    use crate::model::{simulate, Formulation, RunOptions};

    #[test]
    fn every_metric_of_the_reference_run_is_read_and_the_events_are_in_order() {
        let device = Device::from_config(&DeviceConfig::reference()).unwrap();
        let mut o = RunOptions::new(Formulation::Ida, 1e-8);
        o.record = false;
        let run = simulate(&device, &o).unwrap();
        let v: Vec<f64> = ALL.iter().map(|m| m.of_result(&run).unwrap_or_else(|| panic!("{m:?} missing"))).collect();
        assert!(v[0] < v[1] && v[1] < v[2] && v[2] < v[3], "E1..E4 out of order: {v:?}");
        assert!(v.iter().all(|x| x.is_finite() && *x > 0.0), "{v:?}");
        // The gas generator is hotter than the plenum it feeds, and both exceed the ambient.
        let (t_gg, t_pl) = (Metric::TggMax.of_result(&run).unwrap(), Metric::TplMax.of_result(&run).unwrap());
        assert!(t_gg > t_pl && t_pl > device.environment.operation.temperature_k, "{t_gg} {t_pl}");
    }

    #[test]
    fn every_key_and_alias_names_its_metric() {
        for m in ALL {
            assert_eq!(Metric::parse(m.key()), Some(m));
            assert_eq!(Metric::parse(&format!("{m:?}")), Some(m));
        }
        assert_eq!(Metric::parse("p_gg_max"), Some(Metric::PggMax));
        assert_eq!(Metric::parse("nothing"), None);
    }
}
