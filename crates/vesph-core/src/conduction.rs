//! Artificial conduction of the specific thermal energy u, shared by every
//! scheme: Price (2008, J. Comput. Phys. 227, 10040), with his signal
//! velocity for conduction, v_sig^u = sqrt(|p_i - p_j| / ρ̄_ij). That signal
//! velocity is the switch: it vanishes between particles in pressure
//! equilibrium (a contact that is already sharp in p is left alone), and
//! is large across a pressure jump (a blast's hot centre beside cold gas,
//! or the pressure blip that standard SPH makes at a contact).
//!
//! Each pair is further weighted by the relative pressure jump
//! s_ij = |p_i - p_j| / (p_i + p_j), raised to a power k (vesph's choice,
//! formulations.md (F44)). s is at most 1, near 1 between a blast's hot
//! centre and the cold gas beside it, and a few per cent at the pressure
//! noise of a contact or a shear layer, which s^k (k = 2 by default) turns
//! down by another factor s.
//!
//! Conduction and viscosity split the pairs: viscosity acts between
//! approaching particles, conduction between the others (formulations.md
//! (F44)). Across a shock every pair approaches, so conduction does not
//! preheat the gas ahead of it (in the spirit of SPHENIX, Borrow et al.
//! 2022, which turns conduction down where viscosity is strong). Density in
//! it is ρ_h = m (η/h)^D, as in the viscosity
//! (`crate::viscosity::smoothing_length_density`).
//!
//! With gravity, a pressure gradient is no sign of a discontinuity: a star
//! in hydrostatic equilibrium has one everywhere, and Price's signal velocity
//! would conduct heat outwards through it (measured: the n = 1 polytrope's
//! radius grew 14% in three dynamical times). There the signal velocity is
//! v_sig^u = |v_ij·r̂_ij| instead, which vanishes in equilibrium (Wadsley,
//! Veeravalli & Couchman 2008; Price et al. 2018, Phantom, section 2.2.8):
//! `conduction.signal: auto` picks it when gravity or an external potential is on.

/// Parameters of the conduction.
#[derive(Clone, Copy, Debug)]
pub struct Conduction {
    /// strength α_u (0 turns conduction off)
    pub alpha: f64,
    /// the power k of the relative pressure jump |Δp|/(p_i + p_j) that
    /// weights the pair (0: Price's form unweighted)
    pub pressure_jump_power: f64,
    /// the signal velocity |v_ij·r̂_ij| (for self-gravitating flows) instead of
    /// Price's sqrt(|p_i - p_j| / ρ̄_ij)
    pub velocity_signal: bool,
}

impl Conduction {
    /// The pair coefficient κ_ij = α_u s_ij^k v_sig^u / ρ̄_ij for pairs that do not
    /// approach (v_ij·r_ij ≥ 0; 0 for those that do), symmetric in i and j
    /// bit for bit, with v_sig^u Price's sqrt(|Δp|/ρ̄), or v_ij·r_ij / r
    /// (`rinv` = 1/r) with the velocity signal, so that
    ///   dU_i/dt ∋ m_i m_j κ_ij (u_i - u_j) r̂_ij·∇_i W_ij
    /// (formulations.md (F44); Price 2008, for U = m u): antisymmetric in i and j, so the
    /// pair exchanges energy and creates none. With ∇_i W_ij = g dx this is
    /// m_i m_j κ_ij (u_i - u_j) g r, and g < 0 takes energy from the hotter.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn pair(&self, pi: f64, pj: f64, rhoi: f64, rhoj: f64, vdotr: f64, rinv: f64) -> f64 {
        // branch-free for the force loop: receding pairs get 0 through `apart`, and p_i = p_j
        // (both 0 included) through jump = 0. With either signal κ = α s^k (v_sig^u ρ̄) / ρ̄²:
        // Price's v_sig^u ρ̄ = sqrt(|Δp| ρ̄), one square root, and the velocity signal's
        // (v_ij·r_ij / r) ρ̄; the default k = 2 then costs one division (a power function would
        // cost as much as the rest of the pair)
        let rho_mean = 0.5 * (rhoi + rhoj);
        let jump = (pi - pj).abs();
        let apart = if vdotr >= 0.0 { self.alpha } else { 0.0 };
        let signal_rho = if self.velocity_signal {
            vdotr * rinv * rho_mean
        } else {
            (jump * rho_mean).sqrt()
        };
        let rho2 = rho_mean * rho_mean;
        let k = self.pressure_jump_power;
        let (numerator, denominator) = if k == 2.0 {
            let sum = pi + pj;
            (jump * jump * signal_rho, sum * sum * rho2)
        } else if k == 0.0 {
            (signal_rho, rho2)
        } else {
            (
                (jump / (pi + pj).max(f64::MIN_POSITIVE)).powf(k) * signal_rho,
                rho2,
            )
        };
        apart * numerator / denominator.max(f64::MIN_POSITIVE)
    }

    /// dU_i/dt ∋ m_i m_j κ_ij (u_i - u_j) ḡ r, with ∇_i W_ij = ḡ dx (F44).
    #[inline(always)]
    pub fn heat(mi: f64, mj: f64, kappa: f64, ui: f64, uj: f64, gbar: f64, r: f64) -> f64 {
        mi * mj * kappa * (ui - uj) * gbar * r
    }

    /// Whether conduction acts at all.
    #[inline]
    pub fn is_on(&self) -> bool {
        self.alpha > 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_velocity_signal_is_off_at_rest_whatever_the_pressure_gradient() {
        let c = Conduction {
            alpha: 2.0,
            pressure_jump_power: 0.0,
            velocity_signal: true,
        };
        // hydrostatic equilibrium: a pressure gradient, no motion
        assert_eq!(c.pair(2.5, 0.5, 1.0, 3.0, 0.0, 4.0), 0.0);
        // receding at v·r̂ = 0.3: α |v·r̂| / ρ̄, the same both ways; approaching: 0
        let k = c.pair(2.5, 0.5, 1.0, 3.0, 0.6, 0.5);
        assert!((k - 2.0 * 0.3 / 2.0).abs() < 1e-15);
        assert_eq!(k, c.pair(0.5, 2.5, 3.0, 1.0, 0.6, 0.5));
        assert_eq!(c.pair(2.5, 0.5, 1.0, 3.0, -0.6, 0.5), 0.0);
    }

    #[test]
    fn the_switch_is_off_in_pressure_equilibrium_and_symmetric() {
        let c = Conduction {
            alpha: 1.0,
            pressure_jump_power: 0.0,
            velocity_signal: false,
        };
        // a contact in pressure equilibrium: densities 1 and 4, the same p
        assert_eq!(c.pair(0.6, 0.6, 1.0, 4.0, 0.0, 1.0), 0.0);
        // across a jump: α sqrt(|Δp|/ρ̄)/ρ̄, the same both ways
        let k = c.pair(2.5, 0.5, 1.0, 3.0, 0.1, 1.0);
        assert_eq!(k, c.pair(0.5, 2.5, 3.0, 1.0, 0.1, 1.0));
        assert!((k - (2.0f64 / 2.0).sqrt() / 2.0).abs() < 1e-15);
        // at rest it acts; between approaching particles (a shock) it does not
        assert_eq!(c.pair(2.5, 0.5, 1.0, 3.0, 0.0, 1.0), k);
        assert_eq!(c.pair(2.5, 0.5, 1.0, 3.0, -1e-9, 1.0), 0.0);
        assert!(!Conduction {
            alpha: 0.0,
            pressure_jump_power: 0.0,
            velocity_signal: false,
        }
        .is_on());
    }

    #[test]
    fn the_pressure_jump_weight_spares_small_jumps_and_keeps_large_ones() {
        let price = Conduction {
            alpha: 8.0,
            pressure_jump_power: 0.0,
            velocity_signal: false,
        };
        let weighted = Conduction {
            alpha: 8.0,
            pressure_jump_power: 2.0,
            velocity_signal: false,
        };
        let ratio = |pi: f64, pj: f64| {
            weighted.pair(pi, pj, 1.0, 2.0, 0.0, 1.0) / price.pair(pi, pj, 1.0, 2.0, 0.0, 1.0)
        };
        // s = |Δp| / (p_i + p_j): 2% pressure noise is weighted by s² = 1e-4
        assert!((ratio(1.02, 0.98) - 0.02f64.powi(2)).abs() < 1e-15);
        // a blast beside cold gas, p 1e5 against 1e-5: s ≈ 1
        assert!((ratio(1e5, 1e-5) - 1.0).abs() < 1e-9);
        // symmetric bit for bit, and 0 in pressure equilibrium (no 0/0 when both p are 0)
        assert_eq!(
            weighted.pair(3.0, 0.5, 1.0, 2.0, 0.0, 1.0),
            weighted.pair(0.5, 3.0, 2.0, 1.0, 0.0, 1.0)
        );
        assert_eq!(weighted.pair(0.0, 0.0, 1.0, 2.0, 0.0, 1.0), 0.0);
    }
}
