//! In-process values passed between the stages. All are `Copy` and contain
//! only fixed-size arrays, so stepping a stage never allocates.

/// What the plant reports at a tick (docs/decisions.md §2, N2): noisy
/// angles, noisy gyro rates, noisy position and velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// `(phi, theta, psi)` \[rad\].
    pub angles: [f64; 3],
    /// Gyro rates `(phidot, thetadot, psidot)` \[rad/s\] (used only by the gyro pass-through).
    pub gyro: [f64; 3],
    /// Position `(x, y, z)` \[m\].
    pub pos: [f64; 3],
    /// Velocity `(xdot, ydot, zdot)` \[m/s\].
    pub vel: [f64; 3],
}

/// What an estimator hands the controller.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Estimated angles `(phi, theta, psi)` \[rad\] (`x_hat_1,3,5`).
    pub angles: [f64; 3],
    /// Estimated rates \[rad/s\] (`x_hat_2,4,6`).
    pub rates: [f64; 3],
    /// The estimator's value of the angle derivative \[rad/s\]: `rate_hat + z_a`
    /// for the SMO (eq 7, 8), the rate itself otherwise. This is `v1` of the law.
    pub angle_dot: [f64; 3],
    /// Acceleration correction added to the model \[rad/s^2\]: `w + z_b` for the SMO, 0 otherwise.
    pub accel_corr: [f64; 3],
    /// Position `(x, y, z)` \[m\] (eq 8 copies the measurement).
    pub pos: [f64; 3],
    /// Velocity `(xdot, ydot, zdot)` \[m/s\].
    pub vel: [f64; 3],
}

/// What a controller outputs at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// `[u1, u2, u3, u4]`: differential thrusts \[N\], yaw input \[N\], total thrust \[N\].
    pub u: [f64; 4],
    /// Sliding variables per channel `(phi, theta, psi, z, x, y)` (0 for PID).
    pub sliding: [f64; 6],
    /// Desired angles `(phi_d, theta_d, psi_d)` \[rad\] from eq (20).
    pub angle_ref: [f64; 3],
}

/// Position reference at a time: position \[m\], velocity \[m/s\], acceleration \[m/s^2\], `(x, y, z)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    /// Position `(x, y, z)` \[m\].
    pub pos: [f64; 3],
    /// Velocity `(xdot, ydot, zdot)` \[m/s\].
    pub vel: [f64; 3],
    /// Acceleration `(xddot, yddot, zddot)` \[m/s^2\].
    pub acc: [f64; 3],
}

/// True if every value is finite.
pub fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}
