//! The nine cells of the paper's Table 1 and the table files: Markdown, CSV and
//! a PNG of our success rates beside the paper's row.

use std::fmt::Write as _;
use std::path::Path;

use super::{input, CellResult, EvalError};
use crate::io::write_atomic;
use crate::viz::bars::{bar_chart, BarChart, BarGroup};

/// One cell: task, source body, target body.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub task: String,
    pub source: String,
    pub target: String,
}

impl Cell {
    pub fn new(task: &str, source: &str, target: &str) -> Cell {
        Cell { task: task.into(), source: source.into(), target: target.into() }
    }
}

/// Table 1's cells (task, source, target) in the paper's order (cube: Robotiq ->
/// Barrett, Allegro, Wuji; keyboard and bottle: Wuji -> Barrett, Allegro, Robotiq+Stick).
pub const TABLE1: [(&str, &str, &str); 9] = [
    ("cube_pick", "robotiq_2f85", "barrett"),
    ("cube_pick", "robotiq_2f85", "allegro"),
    ("cube_pick", "robotiq_2f85", "wuji"),
    ("keyboard_press", "wuji", "barrett"),
    ("keyboard_press", "wuji", "allegro"),
    ("keyboard_press", "wuji", "robotiq_stick"),
    ("bottle_pump", "wuji", "barrett"),
    ("bottle_pump", "wuji", "allegro"),
    ("bottle_pump", "wuji", "robotiq_stick"),
];

/// The sanity ceilings: each source as its own target.
pub const SELF_CELLS: [(&str, &str, &str); 3] =
    [("cube_pick", "robotiq_2f85", "robotiq_2f85"), ("keyboard_press", "wuji", "wuji"), ("bottle_pump", "wuji", "wuji")];

pub fn cells(list: &[(&str, &str, &str)]) -> Vec<Cell> {
    list.iter().map(|(t, s, g)| Cell::new(t, s, g)).collect()
}

/// The paper's Table 1 rows (success %, cells in [`TABLE1`] order).
pub const PAPER_ORACLE: [f64; 9] = [100.0, 100.0, 100.0, 95.0, 98.0, 100.0, 95.0, 89.0, 100.0];
pub const PAPER_FULL: [f64; 9] = [100.0, 100.0, 100.0, 90.0, 90.0, 100.0, 96.0, 93.0, 100.0];
pub const PAPER_NO_LATENT: [f64; 9] = [88.0, 82.0, 93.0, 76.0, 74.0, 80.0, 77.0, 67.0, 72.0];

/// The paper's row for a mode (`oracle`, `full`, `no-latent`).
pub fn paper_row(mode: &str) -> Option<&'static [f64; 9]> {
    match mode {
        "oracle" => Some(&PAPER_ORACLE),
        "full" => Some(&PAPER_FULL),
        "no-latent" => Some(&PAPER_NO_LATENT),
        _ => None,
    }
}

fn short_body(b: &str) -> &str {
    match b {
        "robotiq_2f85" => "Robotiq",
        "robotiq_stick" => "Robotiq+Stick",
        "barrett" => "Barrett",
        "allegro" => "Allegro",
        "wuji" => "Wuji",
        other => other,
    }
}

fn short_task(t: &str) -> &str {
    match t {
        "cube_pick" => "cube",
        "keyboard_press" => "keyboard",
        "bottle_pump" => "bottle",
        other => other,
    }
}

/// The paper's figure for a cell of `mode`, if the cell is one of Table 1's.
fn paper_for(mode: &str, r: &CellResult) -> Option<f64> {
    let row = paper_row(mode)?;
    TABLE1.iter().position(|&(t, s, g)| t == r.task && s == r.source && g == r.target).map(|i| row[i])
}

/// A Markdown cell of an optional figure: `decimals` places, `-` when absent.
pub(crate) fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map(|v| format!("{v:.decimals$}")).unwrap_or_else(|| "-".into())
}

/// A CSV field of an optional figure: 3 places, empty when absent.
pub(crate) fn csv_opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.3}")).unwrap_or_default()
}

/// Markdown of the cells (Table 1 cells first, then any others) with the paper's figure beside ours.
pub fn markdown(mode: &str, cells: &[CellResult]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "| task | source -> target | ours: success | episodes | paper ({mode}) | decoder contact error (mm) | to a facing body point (mm) | to the labelled point (mm) | measured contact error (mm) | base tracking (mm) | episodes/min |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for r in cells {
        let paper = paper_for(mode, r).map(|p| format!("{p:.0}%")).unwrap_or_else(|| "-".into());
        let _ = writeln!(
            s,
            "| {} | {} -> {} | **{:.0}%** ({}/{}) | {} | {} | {} | {} | {} | {} | {:.2} | {:.0} |",
            short_task(&r.task),
            short_body(&r.source),
            short_body(&r.target),
            r.success_pct(),
            r.successes(),
            r.episodes.len(),
            r.episodes.len(),
            paper,
            opt(r.mean_decoder_contact_mm(), 1),
            opt(r.mean_decoder_opposed_mm(), 1),
            opt(r.mean_decoder_labelled_mm(), 1),
            opt(r.mean_measured_contact_mm(), 1),
            r.mean_tracking_base_mm(),
            r.episodes_per_min()
        );
    }
    s
}

/// CSV of the same (one header line; plain numbers).
pub fn csv(mode: &str, cells: &[CellResult]) -> String {
    let mut s = String::from("mode,task,source,target,episodes,successes,success_pct,paper_pct,decoder_contact_mm,decoder_opposed_mm,unfaced_pct,decoder_labelled_mm,measured_contact_mm,tracking_base_mm,episodes_per_min,discarded,backend_errors,decoder_iterations,press_mm,press_joints,land_mm,stick,slot_rule,peak_lift_mm,peak_depress_mm\n");
    for r in cells {
        let paper = paper_for(mode, r).map(|p| format!("{p}")).unwrap_or_default();
        let _ = writeln!(
            s,
            "{mode},{},{},{},{},{},{:.2},{paper},{},{},{},{},{},{:.3},{:.2},{},{},{},{},{},{},{},{},{:.2},{:.2}",
            r.task,
            r.source,
            r.target,
            r.episodes.len(),
            r.successes(),
            r.success_pct(),
            csv_opt(r.mean_decoder_contact_mm()),
            csv_opt(r.mean_decoder_opposed_mm()),
            csv_opt(r.mean_unfaced_pct()),
            csv_opt(r.mean_decoder_labelled_mm()),
            csv_opt(r.mean_measured_contact_mm()),
            r.mean_tracking_base_mm(),
            r.episodes_per_min(),
            r.discarded,
            r.episodes.iter().filter(|e| e.error.is_some()).count(),
            r.decoder_iterations,
            1000.0 * r.press.depth_m,
            r.press.joints_only,
            1000.0 * r.press.land_m,
            r.press.stick,
            r.slot_rule.name(),
            r.mean_peak_lift_mm(),
            r.mean_peak_depress_mm()
        );
    }
    s
}

/// What ran after the decoder, when anything did: one line naming the press,
/// landing and sticky-contact settings of the cells (each distinct setting once).
fn runtime_line(cells: &[CellResult]) -> String {
    let mut seen: Vec<String> = Vec::new();
    for r in cells.iter().filter(|r| r.press.is_on()) {
        let p = &r.press;
        let mut parts = Vec::new();
        if p.depth_m > 0.0 {
            let through = if p.joints_only { ", through the joints" } else { "" };
            parts.push(format!("press {:.0} mm (activity {:.0} mm{through})", 1000.0 * p.depth_m, 1000.0 * p.activity_m));
        }
        if p.land_m > 0.0 {
            parts.push(format!("landing {:.0} mm{}", 1000.0 * p.land_m, if p.stick { ", sticky contacts" } else { "" }));
        }
        let line = parts.join(", ");
        if !seen.contains(&line) {
            seen.push(line);
        }
    }
    if seen.is_empty() {
        String::new()
    } else {
        format!("After the decoder: {}.\n\n", seen.join("; "))
    }
}

/// Colours of our bars and the paper's.
pub(crate) const OURS_RGB: [u8; 3] = [214, 96, 40];
pub(crate) const PAPER_RGB: [u8; 3] = [130, 130, 130];

/// Writes `<stem>.md`, `<stem>.csv` and `<stem>.png` into `dir` (each atomically).
pub fn write_table(dir: &Path, stem: &str, mode: &str, cells: &[CellResult]) -> Result<(), EvalError> {
    std::fs::create_dir_all(dir).map_err(|e| input(format!("{}: cannot create: {e}", dir.display())))?;
    let md = format!("# Transfer success, mode `{mode}`\n\n{}{}", runtime_line(cells), markdown(mode, cells));
    write_atomic(&dir.join(format!("{stem}.md")), md.as_bytes()).map_err(|e| input(format!("{}: {e}", dir.display())))?;
    write_atomic(&dir.join(format!("{stem}.csv")), csv(mode, cells).as_bytes()).map_err(|e| input(format!("{}: {e}", dir.display())))?;
    let chart = BarChart {
        title: format!("KITE transfer success ({mode}): ours vs the paper's Table 1"),
        y_label: "success (%)".into(),
        series: vec![("ours (this machine)".into(), OURS_RGB), (format!("paper ({mode})"), PAPER_RGB)],
        groups: cells
            .iter()
            .map(|r| BarGroup {
                label: format!("{}\n{}\n-> {}", short_task(&r.task), short_body(&r.source), short_body(&r.target)),
                values: vec![Some(r.success_pct()), paper_for(mode, r)],
            })
            .collect(),
        y_max: 100.0,
        y_step: 20.0,
    };
    bar_chart(&chart, 160 + 110 * cells.len() as u32, 440, &dir.join(format!("{stem}.png"))).map_err(input)
}

/// Markdown of one cell's ceiling ladder ([`super::ladder`]): one row per rung, bottom to top.
pub fn ladder_markdown(rows: &[CellResult]) -> String {
    let mut s = String::new();
    if let Some(r) = rows.first() {
        let _ = writeln!(s, "Ceiling ladder, {} {} -> {}\n", short_task(&r.task), short_body(&r.source), short_body(&r.target));
    }
    let _ = writeln!(s, "| rung | success | episodes | press (mm) | decoder contact error (mm) | to a facing body point (mm) | requests facing no body point | to the labelled point (mm) | measured contact error (mm) | peak lift (mm) | peak key/pump travel (mm) |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | **{:.0}%** ({}/{}) | {} | {:.1} | {} | {} | {} | {} | {} | {:.1} | {:.1} |",
            r.mode,
            r.success_pct(),
            r.successes(),
            r.episodes.len(),
            r.episodes.len(),
            1000.0 * r.press.depth_m,
            opt(r.mean_decoder_contact_mm(), 1),
            opt(r.mean_decoder_opposed_mm(), 1),
            r.mean_unfaced_pct().map(|v| format!("{v:.0}%")).unwrap_or_else(|| "-".into()),
            opt(r.mean_decoder_labelled_mm(), 1),
            opt(r.mean_measured_contact_mm(), 1),
            r.mean_peak_lift_mm(),
            r.mean_peak_depress_mm(),
        );
    }
    s
}

/// Writes a ladder's `<stem>.md`, `.csv` (the cell CSV's columns) and `.png` into `dir`.
pub fn write_ladder(dir: &Path, stem: &str, rows: &[CellResult]) -> Result<(), EvalError> {
    std::fs::create_dir_all(dir).map_err(|e| input(format!("{}: cannot create: {e}", dir.display())))?;
    let md = format!("# {}", ladder_markdown(rows));
    write_atomic(&dir.join(format!("{stem}.md")), md.as_bytes()).map_err(|e| input(format!("{}: {e}", dir.display())))?;
    let mut text = String::new();
    for (i, r) in rows.iter().enumerate() {
        let c = csv(&r.mode, std::slice::from_ref(r));
        text.push_str(if i == 0 { &c } else { c.split_once('\n').map_or("", |(_, rest)| rest) });
    }
    write_atomic(&dir.join(format!("{stem}.csv")), text.as_bytes()).map_err(|e| input(format!("{}: {e}", dir.display())))?;
    let Some(first) = rows.first() else { return Ok(()) };
    let chart = BarChart {
        title: format!("Ceiling ladder: {} {} -> {}", short_task(&first.task), short_body(&first.source), short_body(&first.target)),
        y_label: "success (%)".into(),
        series: vec![("ours (this machine)".into(), OURS_RGB)],
        groups: rows.iter().map(|r| BarGroup { label: r.mode.replace('-', "\n"), values: vec![Some(r.success_pct())] }).collect(),
        y_max: 100.0,
        y_step: 20.0,
    };
    bar_chart(&chart, 200 + 110 * rows.len() as u32, 400, &dir.join(format!("{stem}.png"))).map_err(input)
}

/// Markdown of several cells' ladders: one row per cell, one column per rung
/// ([`super::ladder::LADDER_MODES`]; `-` where a rung does not apply or was not run).
pub fn ladder_table_markdown(ladders: &[Vec<CellResult>]) -> String {
    use super::ladder::LADDER_MODES;
    let mut s = String::new();
    let _ = writeln!(s, "| task | source -> target | {} | paper (oracle) |", LADDER_MODES.join(" | "));
    let _ = writeln!(s, "|---|---|{}---|", "---|".repeat(LADDER_MODES.len()));
    for rows in ladders {
        let Some(first) = rows.first() else { continue };
        let rungs: Vec<String> =
            LADDER_MODES.iter().map(|m| rows.iter().find(|r| r.mode == *m).map(|r| format!("{:.0}%", r.success_pct())).unwrap_or_else(|| "-".into())).collect();
        let paper = paper_for("oracle", first).map(|p| format!("{p:.0}%")).unwrap_or_else(|| "-".into());
        let _ =
            writeln!(s, "| {} | {} -> {} | {} | {paper} |", short_task(&first.task), short_body(&first.source), short_body(&first.target), rungs.join(" | "));
    }
    s
}

/// Writes the ladders of several cells as `<stem>.md`, `.csv` (one line per cell and rung) and `.png` into `dir`.
pub fn write_ladder_table(dir: &Path, stem: &str, ladders: &[Vec<CellResult>]) -> Result<(), EvalError> {
    use super::ladder::LADDER_MODES;
    std::fs::create_dir_all(dir).map_err(|e| input(format!("{}: cannot create: {e}", dir.display())))?;
    let md = format!("# Ceiling ladder: success per rung and cell\n\n{}", ladder_table_markdown(ladders));
    write_atomic(&dir.join(format!("{stem}.md")), md.as_bytes()).map_err(|e| input(format!("{}: {e}", dir.display())))?;
    let mut text = String::new();
    for r in ladders.iter().flatten() {
        let c = csv(&r.mode, std::slice::from_ref(r));
        text.push_str(if text.is_empty() { &c } else { c.split_once('\n').map_or("", |(_, rest)| rest) });
    }
    write_atomic(&dir.join(format!("{stem}.csv")), text.as_bytes()).map_err(|e| input(format!("{}: {e}", dir.display())))?;
    const RUNG_RGB: [[u8; 3]; 5] = [[90, 90, 90], [150, 150, 150], [60, 130, 200], [214, 96, 40], [120, 60, 160]];
    let groups: Vec<BarGroup> = ladders
        .iter()
        .filter_map(|rows| {
            let first = rows.first()?;
            let values = LADDER_MODES.iter().map(|m| rows.iter().find(|r| r.mode == *m).map(|r| r.success_pct())).collect();
            Some(BarGroup { label: format!("{}\n{}\n-> {}", short_task(&first.task), short_body(&first.source), short_body(&first.target)), values })
        })
        .collect();
    if groups.is_empty() {
        return Ok(());
    }
    let chart = BarChart {
        title: "Ceiling ladder: where each cell loses success (missing bar: rung not applicable or not run)".into(),
        y_label: "success (%)".into(),
        series: LADDER_MODES.iter().zip(RUNG_RGB).map(|(m, c)| (m.to_string(), c)).collect(),
        groups,
        y_max: 100.0,
        y_step: 20.0,
    };
    bar_chart(&chart, 200 + 150 * ladders.len() as u32, 460, &dir.join(format!("{stem}.png"))).map_err(input)
}
