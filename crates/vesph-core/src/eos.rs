//! Equations of state: pressure and sound speed from density and specific
//! energy, and the inverse the pressure-power scheme needs (formulations.md
//! (F25), (F26); notes [28], [29]).

/// An equation of state p(ρ, u).
pub trait EquationOfState: Send + Sync {
    /// Pressure from mass density `rho` and specific internal energy `u`.
    fn pressure(&self, rho: f64, u: f64) -> f64;
    /// Adiabatic sound speed.
    fn sound_speed(&self, rho: f64, u: f64) -> f64;
    /// The volume V at which a particle of internal energy U = m u has pressure `p`
    /// (the map V = V(p, U) behind Z = f(y, U), formulations.md (F26), notes [29]).
    fn volume_for_pressure(&self, p: f64, energy: f64) -> f64;
    /// d ln V / d ln p of [`Self::volume_for_pressure`] at fixed U: -1 for the
    /// ideal gas, -p/(p + γ p∞) for the stiffened gas (pa's Newton Jacobian).
    fn dlnv_dlnp(&self, p: f64) -> f64;
    /// True for the ideal gas, where Z = (γ-1) U y^(1-1/α) and α = 1 needs no iteration.
    fn is_ideal(&self) -> bool;
    /// The adiabatic index γ.
    fn gamma(&self) -> f64;
    /// A short name for messages ("ideal-gas", "stiffened-gas").
    fn name(&self) -> &'static str;
}

/// The ideal gas p = (γ - 1) ρ u.
#[derive(Clone, Copy, Debug)]
pub struct IdealGas {
    /// adiabatic index γ (> 1)
    pub gamma: f64,
}

impl EquationOfState for IdealGas {
    #[inline]
    fn pressure(&self, rho: f64, u: f64) -> f64 {
        (self.gamma - 1.0) * rho * u
    }
    #[inline]
    fn sound_speed(&self, _rho: f64, u: f64) -> f64 {
        (self.gamma * (self.gamma - 1.0) * u).sqrt()
    }
    #[inline]
    fn volume_for_pressure(&self, p: f64, energy: f64) -> f64 {
        (self.gamma - 1.0) * energy / p
    }
    fn dlnv_dlnp(&self, _p: f64) -> f64 {
        -1.0
    }
    fn is_ideal(&self) -> bool {
        true
    }
    fn gamma(&self) -> f64 {
        self.gamma
    }
    fn name(&self) -> &'static str {
        "ideal-gas"
    }
}

/// The stiffened gas p = (γ - 1) ρ u - γ p∞ (Harlow & Amsden 1971), a simple
/// model of liquids; p∞ = 0 is the ideal gas.
#[derive(Clone, Copy, Debug)]
pub struct StiffenedGas {
    /// adiabatic index γ (> 1)
    pub gamma: f64,
    /// stiffening pressure p∞ (≥ 0)
    pub p_inf: f64,
}

impl EquationOfState for StiffenedGas {
    #[inline]
    fn pressure(&self, rho: f64, u: f64) -> f64 {
        (self.gamma - 1.0) * rho * u - self.gamma * self.p_inf
    }
    /// c² = γ (p + p∞) / ρ
    #[inline]
    fn sound_speed(&self, rho: f64, u: f64) -> f64 {
        let p = self.pressure(rho, u);
        (self.gamma * (p + self.p_inf) / rho).max(0.0).sqrt()
    }
    #[inline]
    fn volume_for_pressure(&self, p: f64, energy: f64) -> f64 {
        (self.gamma - 1.0) * energy / (p + self.gamma * self.p_inf)
    }
    fn dlnv_dlnp(&self, p: f64) -> f64 {
        -p / (p + self.gamma * self.p_inf)
    }
    fn is_ideal(&self) -> bool {
        self.p_inf == 0.0
    }
    fn gamma(&self) -> f64 {
        self.gamma
    }
    fn name(&self) -> &'static str {
        "stiffened-gas"
    }
}

/// The run-time choice of equation of state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EosChoice {
    /// the ideal gas ([`IdealGas`])
    Ideal,
    /// the stiffened gas ([`StiffenedGas`])
    Stiffened {
        /// stiffening pressure p∞ (≥ 0)
        p_inf: f64,
    },
}

impl EosChoice {
    /// The equation of state with adiabatic index `gamma`.
    pub fn build(&self, gamma: f64) -> Box<dyn EquationOfState> {
        match *self {
            EosChoice::Ideal => Box::new(IdealGas { gamma }),
            EosChoice::Stiffened { p_inf } => Box::new(StiffenedGas { gamma, p_inf }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volume_for_pressure_inverts_the_pressure() {
        let eos: [Box<dyn EquationOfState>; 2] = [
            Box::new(IdealGas { gamma: 1.4 }),
            Box::new(StiffenedGas {
                gamma: 4.4,
                p_inf: 6.0,
            }),
        ];
        for e in &eos {
            let (m, u) = (0.7, 3.0);
            for p in [0.1, 1.0, 25.0] {
                let v = e.volume_for_pressure(p, m * u);
                assert!(
                    (e.pressure(m / v, u) / p - 1.0).abs() < 1e-13,
                    "{}",
                    e.name()
                );
            }
        }
    }

    #[test]
    fn stiffened_gas_with_zero_p_inf_is_the_ideal_gas() {
        let (a, b) = (
            IdealGas { gamma: 1.4 },
            StiffenedGas {
                gamma: 1.4,
                p_inf: 0.0,
            },
        );
        assert_eq!(a.pressure(2.0, 3.0), b.pressure(2.0, 3.0));
        assert!((a.sound_speed(2.0, 3.0) - b.sound_speed(2.0, 3.0)).abs() < 1e-14);
        assert!(b.is_ideal());
    }
}
