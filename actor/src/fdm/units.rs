//! Unit conversions. Exact by definition (NIST SP 811, Appendix B).

pub const FT_TO_M: f64 = 0.3048;
pub const M_TO_FT: f64 = 1.0 / FT_TO_M;
pub const KT_TO_MPS: f64 = 1852.0 / 3600.0;
pub const MPS_TO_KT: f64 = 1.0 / KT_TO_MPS;
pub const FPM_TO_MPS: f64 = FT_TO_M / 60.0;
pub const LBF_TO_N: f64 = 4.448_221_615_260_5;
pub const LB_TO_KG: f64 = 0.453_592_37;
pub const SLUG_TO_KG: f64 = 14.593_902_937_206_4;
pub const SLUG_FT2_TO_KG_M2: f64 = SLUG_TO_KG * FT_TO_M * FT_TO_M;
pub const IN_TO_M: f64 = 0.0254;
/// Standard gravity, m/s² (CGPM 1901).
pub const G0: f64 = 9.806_65;
