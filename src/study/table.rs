//! The study commands' results as text tables (stdout) and CSV files
//! (beside the recordings).

use super::StudyError;
use super::report::{DkbReport, IsolatedReport, RunInfo};
use std::fmt::Write;
use std::path::Path;

fn runs_text(out: &mut String, runs: &[RunInfo]) {
    for r in runs {
        let _ = writeln!(
            out,
            "run {}: {} (supervisor {}), quadriceps RMSE {:.2} N (max {:.2} N), {:.1} s rig time in {:.2} s ({:.0}x), {}",
            r.profile,
            r.state,
            r.supervisor_state,
            r.quad_rmse_n,
            r.quad_max_abs_error_n,
            r.rig_time_s,
            r.wall_time_s,
            r.realtime_factor,
            r.recording
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or("no recording".into())
        );
        if let Some(e) = &r.error {
            let _ = writeln!(out, "  error: {e}");
        }
    }
}

/// The isolated-loading table.
pub fn isolated_text(r: &IsolatedReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Isolated quadriceps loading, {} patella, {}–{} N, {} cycles (P-F force of the femur on the patella at the quadriceps peaks, patella frame: ml + lateral, ap + anterior, si + superior)",
        r.patella.name(),
        r.quad_range_n[0],
        r.quad_range_n[1],
        r.cycles
    );
    let _ = writeln!(
        out,
        "{:>7} {:>8} {:>9} {:>9} {:>9} {:>9} {:>7} {:>9} {:>9} {:>7} {:>7}",
        "flexion", "quad N", "P-F ml", "P-F ap", "P-F si", "|P-F|", "ap/quad", "tendon N", "T-F N", "wrap N", "RMSE N"
    );
    for e in &r.results {
        let _ = writeln!(
            out,
            "{:>7.1} {:>8.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>6.1}% {:>9.1} {:>9.1} {:>7.1} {:>7.2}",
            e.flexion_deg,
            e.quad_force_n,
            e.pf_force_n.ml,
            e.pf_force_n.ap,
            e.pf_force_n.si,
            e.pf_force_n.resultant,
            100.0 * e.pf_force_n.ap / e.quad_force_n,
            e.patellar_tendon_n,
            e.tf_compression_n,
            e.wrap_force_n,
            e.quad_rmse_n
        );
    }
    runs_text(&mut out, &r.runs);
    if let Some(p) = &r.table_csv {
        let _ = writeln!(out, "table: {}", p.display());
    }
    out
}

/// The DKB table, every `step_deg` degrees.
pub fn dkb_text(r: &DkbReport, step_deg: usize) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Deep knee bend, {} patella, 0–{}°, {} cycles at {} Hz, {} N quadriceps (P-F force of the femur on the patella, patella frame; kinematics Grood–Suntay from the tracker)",
        r.patella.name(),
        r.max_flexion_deg,
        r.cycles,
        r.frequency_hz,
        r.quad_setpoint_n
    );
    let _ = writeln!(
        out,
        "{:>9} {:>7} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "direction",
        "flexion",
        "quad N",
        "P-F ml",
        "P-F ap",
        "P-F si",
        "|P-F|",
        "T-F N",
        "tendon N",
        "wrap N",
        "TF ap mm",
        "TF ie °",
        "PF ml mm",
        "PF fl °",
        "LP m ap",
        "LP l ap",
        "ax rot °"
    );
    for s in r
        .samples
        .iter()
        .filter(|s| (s.flexion_deg as usize).is_multiple_of(step_deg.max(1)))
    {
        let _ = writeln!(
            out,
            "{:>9} {:>7.0} {:>7.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>7.1} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2}",
            s.phase.name(),
            s.flexion_deg,
            s.quad_force_n,
            s.pf_force_n.ml,
            s.pf_force_n.ap,
            s.pf_force_n.si,
            s.pf_force_n.resultant,
            s.tf_compression_n,
            s.patellar_tendon_n,
            s.wrap_force_n,
            s.tf_kinematics.ap_mm,
            s.tf_kinematics.internal_deg,
            s.pf_kinematics.ml_mm,
            s.pf_kinematics.flexion_deg,
            s.lowest_points.medial_mm[1],
            s.lowest_points.lateral_mm[1],
            s.lowest_points.axial_rotation_deg
        );
    }
    runs_text(&mut out, &r.runs);
    if let Some(p) = &r.table_csv {
        let _ = writeln!(out, "table (every degree): {}", p.display());
    }
    out
}

fn write_rows(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<String>>) -> Result<(), StudyError> {
    let err = |source| StudyError::Csv {
        path: path.to_path_buf(),
        source,
    };
    let mut w = csv::Writer::from_path(path).map_err(err)?;
    w.write_record(header).map_err(err)?;
    for r in rows {
        w.write_record(&r).map_err(err)?;
    }
    w.flush().map_err(|e| err(e.into()))?;
    Ok(())
}

/// The isolated-loading table as CSV.
pub fn write_isolated_csv(r: &IsolatedReport, path: &Path) -> Result<(), StudyError> {
    let header = [
        "flexion_deg",
        "quad_force_n",
        "pf_ml_n",
        "pf_ap_n",
        "pf_si_n",
        "pf_resultant_n",
        "patellar_tendon_n",
        "tf_compression_n",
        "wrap_force_n",
        "cycles",
        "quad_rmse_n",
        "recording",
    ];
    let rows = r.results.iter().map(|e| {
        vec![
            e.flexion_deg.to_string(),
            e.quad_force_n.to_string(),
            e.pf_force_n.ml.to_string(),
            e.pf_force_n.ap.to_string(),
            e.pf_force_n.si.to_string(),
            e.pf_force_n.resultant.to_string(),
            e.patellar_tendon_n.to_string(),
            e.tf_compression_n.to_string(),
            e.wrap_force_n.to_string(),
            e.cycles.to_string(),
            e.quad_rmse_n.to_string(),
            e.recording
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
        ]
    });
    write_rows(path, &header, rows)
}

/// The DKB samples as CSV (every degree and direction).
pub fn write_dkb_csv(r: &DkbReport, path: &Path) -> Result<(), StudyError> {
    let header = [
        "phase",
        "flexion_deg",
        "samples_averaged",
        "quad_force_n",
        "pf_ml_n",
        "pf_ap_n",
        "pf_si_n",
        "pf_resultant_n",
        "tf_compression_n",
        "patellar_tendon_n",
        "wrap_force_n",
        "tf_flexion_deg",
        "tf_varus_deg",
        "tf_internal_deg",
        "tf_ml_mm",
        "tf_ap_mm",
        "tf_si_mm",
        "pf_flexion_deg",
        "pf_varus_deg",
        "pf_internal_deg",
        "pf_ml_mm",
        "pf_ap_mm",
        "pf_si_mm",
        "lowest_medial_ml_mm",
        "lowest_medial_ap_mm",
        "lowest_medial_si_mm",
        "lowest_lateral_ml_mm",
        "lowest_lateral_ap_mm",
        "lowest_lateral_si_mm",
        "axial_rotation_deg",
    ];
    let rows = r.samples.iter().map(|s| {
        let t = &s.tf_kinematics;
        let p = &s.pf_kinematics;
        let (m, l) = (s.lowest_points.medial_mm, s.lowest_points.lateral_mm);
        let mut v = vec![
            s.phase.name().to_string(),
            s.flexion_deg.to_string(),
            s.samples_averaged.to_string(),
        ];
        v.extend(
            [
                s.quad_force_n,
                s.pf_force_n.ml,
                s.pf_force_n.ap,
                s.pf_force_n.si,
                s.pf_force_n.resultant,
                s.tf_compression_n,
                s.patellar_tendon_n,
                s.wrap_force_n,
                t.flexion_deg,
                t.varus_deg,
                t.internal_deg,
                t.ml_mm,
                t.ap_mm,
                t.si_mm,
                p.flexion_deg,
                p.varus_deg,
                p.internal_deg,
                p.ml_mm,
                p.ap_mm,
                p.si_mm,
                m[0],
                m[1],
                m[2],
                l[0],
                l[1],
                l[2],
                s.lowest_points.axial_rotation_deg,
            ]
            .iter()
            .map(|x| x.to_string()),
        );
        v
    });
    write_rows(path, &header, rows)
}
