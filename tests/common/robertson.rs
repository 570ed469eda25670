//! SUNDIALS' Robertson kinetics problems (cvRoberts_dns, idaRoberts_dns) with their analytic
//! Jacobians and root functions, as the examples define them.

use pddsim::solver::{CallbackError, DaeSystem, DenseMatrixView, OdeSystem};

/// Robertson kinetics as an ODE, with the example's analytic Jacobian and root functions.
pub struct RobertsOde;

impl OdeSystem for RobertsOde {
    fn rhs(&mut self, _t: f64, y: &[f64], yd: &mut [f64]) -> Result<(), CallbackError> {
        yd[0] = -0.04 * y[0] + 1.0e4 * y[1] * y[2];
        yd[2] = 3.0e7 * y[1] * y[1];
        yd[1] = -yd[0] - yd[2];
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(&mut self, _t: f64, y: &[f64], _fy: &[f64], j: &mut DenseMatrixView<'_>) -> Result<(), CallbackError> {
        j.fill(0.0);
        j.set(0, 0, -0.04);
        j.set(0, 1, 1.0e4 * y[2]);
        j.set(0, 2, 1.0e4 * y[1]);
        j.set(1, 0, 0.04);
        j.set(1, 1, -1.0e4 * y[2] - 6.0e7 * y[1]);
        j.set(1, 2, -1.0e4 * y[1]);
        j.set(2, 1, 6.0e7 * y[1]);
        Ok(())
    }
    fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        g[0] = y[0] - 1.0e-4;
        g[1] = y[2] - 0.01;
        Ok(())
    }
}

/// Robertson kinetics as a DAE (mass conservation as the algebraic equation).
pub struct RobertsDae;

impl DaeSystem for RobertsDae {
    fn residual(&mut self, _t: f64, y: &[f64], yp: &[f64], r: &mut [f64]) -> Result<(), CallbackError> {
        r[0] = -0.04 * y[0] + 1.0e4 * y[1] * y[2];
        r[1] = -r[0] - 3.0e7 * y[1] * y[1] - yp[1];
        r[0] -= yp[0];
        r[2] = y[0] + y[1] + y[2] - 1.0;
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        _t: f64,
        cj: f64,
        y: &[f64],
        _yp: &[f64],
        _r: &[f64],
        j: &mut DenseMatrixView<'_>,
    ) -> Result<(), CallbackError> {
        j.set(0, 0, -0.04 - cj);
        j.set(1, 0, 0.04);
        j.set(2, 0, 1.0);
        j.set(0, 1, 1.0e4 * y[2]);
        j.set(1, 1, -1.0e4 * y[2] - 6.0e7 * y[1] - cj);
        j.set(2, 1, 1.0);
        j.set(0, 2, 1.0e4 * y[1]);
        j.set(1, 2, -1.0e4 * y[1]);
        j.set(2, 2, 1.0);
        Ok(())
    }
    fn roots(&mut self, _t: f64, y: &[f64], _yp: &[f64], g: &mut [f64]) -> Result<(), CallbackError> {
        g[0] = y[0] - 1.0e-4;
        g[1] = y[2] - 0.01;
        Ok(())
    }
}
