//! Artificial viscosity: Monaghan (1997) signal-velocity form with the
//! Balsara (1995) switch, shared by every scheme. Density in it is ρ = m/V.

/// Parameters of the viscosity.
#[derive(Clone, Copy, Debug)]
pub struct Viscosity {
    /// strength α (0 turns viscosity off)
    pub alpha: f64,
    /// signal-velocity coefficient: v_sig = c_i + c_j - β w_ij
    pub beta: f64,
    /// apply the Balsara switch
    pub balsara: bool,
}

impl Viscosity {
    /// Π_ij = -(α/2) v_sig w_ij / ρ̄_ij for approaching pairs (w_ij = v_ij·r_ij/r < 0),
    /// scaled by the mean Balsara factor; Monaghan (1997) eq. 4.2, Springel (2005) eq. 14.
    /// Returns (Π_ij, v_sig_ij); Π_ij = 0 for receding pairs, without a branch.
    /// `rinv` is 1/r_ij. Symmetric in i and j bit for bit.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn pair(
        &self,
        vdotr: f64,
        rinv: f64,
        ci: f64,
        cj: f64,
        rhoi: f64,
        rhoj: f64,
        fi: f64,
        fj: f64,
    ) -> (f64, f64) {
        let w = vdotr.min(0.0) * rinv;
        let vsig = ci + cj - self.beta * w;
        let rho_mean = 0.5 * (rhoi + rhoj);
        let switch = 0.5 * (fi + fj);
        (-0.5 * self.alpha * vsig * w / rho_mean * switch, vsig)
    }

    /// The Balsara factor |∇·v| / (|∇·v| + |∇×v| + 1e-4 c/h).
    #[inline]
    pub fn balsara_factor(&self, div_v: f64, curl_v: f64, c: f64, h: f64) -> f64 {
        if !self.balsara {
            return 1.0;
        }
        let d = div_v.abs();
        d / (d + curl_v + 1e-4 * c / h)
    }
}
