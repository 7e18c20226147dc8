//! Artificial viscosity: Monaghan (1997) signal-velocity form with the
//! Balsara (1995) switch, shared by every scheme, and optionally the
//! time-dependent strength of Cullen & Dehnen (2010, MNRAS 408, 669).
//! The density in it is the one the particle's smoothing length stands for,
//! ρ_h = m (η/h)^D ([`smoothing_length_density`]), not the scheme's m/V.

/// The density that particle i's smoothing length stands for,
/// ρ_h,i = m_i (η/h_i)^D, which the dissipation terms (viscosity (F41) and
/// conduction (F44)) use (formulations.md §5). Where h follows the volume,
/// h = η V^(1/D) (ssph, disph: the smoothing pass), this is m/V to the h
/// tolerance. Where h follows the number density, h = η n^(-1/D) (pa,
/// volume: (F40)), it is m n, while m/V can be 10⁴ times larger: a cold
/// particle beside hot gas has a tiny V = Z/y but keeps its neighbours in
/// its kernel, and with ρ = m/V it would feel almost none of the viscosity
/// (Π ∝ 1/ρ̄) as a blast ran over it. Evaluated from the support H = γ_K h
/// as `scale` m / H^D, with `scale` = [`density_scale`] = (η γ_K)^D.
#[inline(always)]
pub fn smoothing_length_density<const D: usize>(mass: f64, inv_support: f64, scale: f64) -> f64 {
    scale * mass * inv_support.powi(D as i32)
}

/// (η γ_K)^D, the scale of [`smoothing_length_density`] for the kernel's
/// support ratio γ_K = H/h.
pub fn density_scale(eta: f64, support_ratio: f64, dim: usize) -> f64 {
    (eta * support_ratio).powi(dim as i32)
}

/// Parameters of the viscosity.
#[derive(Clone, Copy, Debug)]
pub struct Viscosity {
    /// strength α (0 turns viscosity off); with the time-dependent switch, its largest value α_max
    pub alpha: f64,
    /// signal-velocity coefficient: v_sig = c_i + c_j - β w_ij
    pub beta: f64,
    /// apply the Balsara switch
    pub balsara: bool,
    /// evolve each particle's α_i with the Cullen & Dehnen (2010) shock indicator
    pub time_dependent: bool,
    /// the time-dependent α_i decays towards this away from shocks
    pub alpha_min: f64,
    /// ℓ in the decay time τ_i = H_i / (2 ℓ v_sig,i) of the time-dependent α_i
    pub decay_length: f64,
}

impl Viscosity {
    /// Π_ij = -(ᾱ_ij/2) v_sig w_ij / ρ̄_ij for approaching pairs (w_ij = v_ij·r_ij/r < 0),
    /// with ᾱ_ij = ½(α_i + α_j), scaled by the mean Balsara factor (formulations.md
    /// (F41)); Monaghan (1997) eq. 4.2, Springel (2005) eq. 14. Returns (Π_ij, v_sig_ij); Π_ij = 0 for
    /// receding pairs, without a branch. `rinv` is 1/r_ij. Symmetric in i and j
    /// bit for bit.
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
        alphai: f64,
        alphaj: f64,
    ) -> (f64, f64) {
        let w = vdotr.min(0.0) * rinv;
        let vsig = ci + cj - self.beta * w;
        let rho_mean = 0.5 * (rhoi + rhoj);
        let switch = 0.5 * (fi + fj);
        let alpha = 0.5 * (alphai + alphaj);
        (-0.5 * alpha * vsig * w / rho_mean * switch, vsig)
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

    /// A particle's α_i at the end of a step of `dt` over which (∇·v)_i went
    /// from `div_before` to `div_now`, with support radius H and signal
    /// velocity v_sig (Cullen & Dehnen 2010; formulations.md (F42), (F43)):
    ///   A_i     = max(-d(∇·v)_i/dt, 0)                      the shock indicator
    ///   α_loc,i = α_max H_i² A_i / (v_sig,i² + H_i² A_i)
    ///   α_i     = α_loc,i                                   if α_i < α_loc,i (a shock arrives)
    ///   α_i     = α_loc,i + (α_i - α_loc,i) e^(-dt/τ_i)     otherwise, τ_i = H_i / (2 ℓ v_sig,i)
    /// and at least α_min. Cullen & Dehnen multiply A_i by a limiter ξ_i
    /// against shear; here the Balsara factor in [`Self::pair`] does that job.
    /// With the switch off this is the constant α; with no time passed, α_i
    /// is kept (so recomputing a state changes nothing).
    #[inline]
    pub fn evolve_alpha(
        &self,
        alpha: f64,
        div_now: f64,
        div_before: f64,
        dt: f64,
        support: f64,
        vsig: f64,
    ) -> f64 {
        if !self.time_dependent {
            return self.alpha;
        }
        if !(dt > 0.0) {
            return alpha;
        }
        let indicator = (-(div_now - div_before) / dt).max(0.0);
        let h2a = support * support * indicator;
        let local = if h2a > 0.0 {
            self.alpha * h2a / (vsig * vsig + h2a)
        } else {
            0.0
        };
        let evolved = if alpha < local {
            local
        } else {
            local + (alpha - local) * (-dt * 2.0 * self.decay_length * vsig / support).exp()
        };
        evolved.max(self.alpha_min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cd() -> Viscosity {
        Viscosity {
            alpha: 2.0,
            beta: 3.0,
            balsara: false,
            time_dependent: true,
            alpha_min: 0.05,
            decay_length: 0.05,
        }
    }

    #[test]
    fn a_shock_raises_alpha_at_once_and_a_smooth_flow_lets_it_decay_with_tau() {
        let v = cd();
        let (h, c) = (0.1, 1.0);
        // a strong compression: -d(div v)/dt = 1e4, H² A = 100 c², α_loc = α_max 100/(1 + 100)
        let a = v.evolve_alpha(0.1, -100.0, 0.0, 0.01, h, c);
        assert!((a - 2.0 * 100.0 / 101.0).abs() < 1e-12, "{a}");
        // no compression: e-folds over τ = H / (2 ℓ c) = 1
        let a = v.evolve_alpha(1.0, -1.0, -1.0, 1.0, h, c);
        assert!((a - (-1.0f64).exp()).abs() < 1e-12, "{a}");
        // never below α_min, and unchanged when no time has passed
        assert_eq!(v.evolve_alpha(0.06, 0.0, 0.0, 1e3, h, c), 0.05);
        assert_eq!(v.evolve_alpha(0.7, -5.0, 3.0, 0.0, h, c), 0.7);
        // expansion (div v rising) is no shock
        assert!(v.evolve_alpha(0.05, 1.0, 0.0, 0.01, h, c) == 0.05);
    }

    #[test]
    fn the_constant_switch_is_alpha_everywhere() {
        let v = Viscosity {
            time_dependent: false,
            ..cd()
        };
        assert_eq!(v.evolve_alpha(0.3, -100.0, 0.0, 0.01, 0.1, 1.0), 2.0);
    }
}
