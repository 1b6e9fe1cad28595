//! The channels a comparison knows: their names in the tidy CSV, units,
//! what they are and their sign conventions. The order here is the order of
//! the value array every [`super::data::Sample`] carries.

/// Number of channels.
pub const N: usize = 26;

/// One channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channel {
    /// Name in the tidy CSV, JSON and tables (`snake_case`, unit suffix).
    pub name: &'static str,
    /// Unit (fixed per channel).
    pub unit: &'static str,
    /// Axis label in tables and figures.
    pub label: &'static str,
    /// Sign convention.
    pub sign: &'static str,
}

const fn ch(name: &'static str, unit: &'static str, label: &'static str, sign: &'static str) -> Channel {
    Channel {
        name,
        unit,
        label,
        sign,
    }
}

/// Every channel, in value-array order.
pub const CHANNELS: [Channel; N] = [
    ch("quad_force_n", "N", "quadriceps force", "+ tension"),
    ch("pf_force_ml_n", "N", "P-F force M-L", "+ lateral"),
    ch("pf_force_ap_n", "N", "P-F force A-P", "+ anterior"),
    ch("pf_force_si_n", "N", "P-F force S-I", "+ superior"),
    ch("tf_flexion_deg", "deg", "T-F F-E", "+ flexion"),
    ch("tf_varus_deg", "deg", "T-F V-V", "+ varus"),
    ch("tf_internal_deg", "deg", "T-F I-E", "+ internal"),
    ch("tf_ml_mm", "mm", "T-F M-L", "+ lateral"),
    ch("tf_ap_mm", "mm", "T-F A-P", "+ anterior"),
    ch("tf_si_mm", "mm", "T-F S-I", "+ superior"),
    ch("pf_flexion_deg", "deg", "P-F F-E", "+ flexion"),
    ch("pf_varus_deg", "deg", "P-F V-V (tilt)", "+ varus"),
    ch("pf_internal_deg", "deg", "P-F I-E (rotation)", "+ internal"),
    ch("pf_ml_mm", "mm", "P-F M-L", "+ lateral"),
    ch("pf_ap_mm", "mm", "P-F A-P", "+ anterior"),
    ch("pf_si_mm", "mm", "P-F S-I", "+ superior"),
    ch("lowest_medial_ml_mm", "mm", "medial lowest point M-L", "+ lateral"),
    ch("lowest_medial_ap_mm", "mm", "medial lowest point A-P", "+ anterior"),
    ch("lowest_medial_si_mm", "mm", "medial lowest point S-I", "+ superior"),
    ch("lowest_lateral_ml_mm", "mm", "lateral lowest point M-L", "+ lateral"),
    ch("lowest_lateral_ap_mm", "mm", "lateral lowest point A-P", "+ anterior"),
    ch("lowest_lateral_si_mm", "mm", "lateral lowest point S-I", "+ superior"),
    ch("tf_compression_n", "N", "T-F compression (model)", "+ compressive"),
    ch("tf_medial_n", "N", "T-F medial contact (model)", "+ compressive"),
    ch("tf_lateral_n", "N", "T-F lateral contact (model)", "+ compressive"),
    ch("patellar_tendon_n", "N", "patellar tendon (model)", "+ tension"),
];

/// Index of the quadriceps force.
pub const QUAD: usize = 0;
/// P-F force M-L, A-P, S-I.
pub const PF_FORCE: [usize; 3] = [1, 2, 3];
/// T-F kinematics: F-E, V-V, I-E, M-L, A-P, S-I.
pub const TF_KIN: [usize; 6] = [4, 5, 6, 7, 8, 9];
/// P-F kinematics: F-E, V-V, I-E, M-L, A-P, S-I.
pub const PF_KIN: [usize; 6] = [10, 11, 12, 13, 14, 15];
/// Lowest points: medial M-L, A-P, S-I, then lateral.
pub const LOWEST: [usize; 6] = [16, 17, 18, 19, 20, 21];
/// Model T-F loads: compression, medial, lateral.
pub const TF_LOADS: [usize; 3] = [22, 23, 24];
/// Patellar tendon tension.
pub const TENDON: usize = 25;

/// The channel named `name`.
pub fn index(name: &str) -> Option<usize> {
    CHANNELS.iter().position(|c| c.name == name)
}

/// `label (unit, sign)`, as axes and table headers write it.
pub fn axis_label(i: usize) -> String {
    let c = &CHANNELS[i];
    format!("{} ({}, {})", c.label, c.unit, c.sign)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_end_in_their_unit() {
        for (i, c) in CHANNELS.iter().enumerate() {
            assert_eq!(index(c.name), Some(i));
            let suffix = match c.unit {
                "N" => "_n",
                "deg" => "_deg",
                _ => "_mm",
            };
            assert!(c.name.ends_with(suffix), "{}", c.name);
        }
    }
}
