//! Capture grids: rows of photos at one pitch, evenly spaced in yaw — the grammar of the CLI's
//! `--grid` and the page's grid editor, `"PITCH:COUNT[:YAW0[:STEP]],..."` in degrees (pitch up
//! positive, yaw to the right positive; image k of a row has yaw `YAW0 + k·STEP`, STEP 360/COUNT
//! unless given; images numbered row by row in the order the rows are given). YAW0 is within
//! ±360°, a STEP at least [`MIN_YAW_STEP_DEG`] and at most 360° either way.

use crate::error::{Error, Result};
use crate::geometry::rotation::{from_yaw_pitch_roll, Quat};

/// The smallest yaw step between neighbouring photos of a row, degrees (a smaller one is a typo:
/// no two photos of a capture are that close).
pub const MIN_YAW_STEP_DEG: f64 = 0.1;

/// One row of a capture grid: photos at one pitch, evenly spaced in yaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridRow {
    /// Degrees, up positive.
    pub pitch_deg: f64,
    /// Photos in the row.
    pub count: usize,
    /// Yaw of the row's first photo, degrees, to the right positive.
    pub yaw0_deg: f64,
    /// Yaw between neighbouring photos, degrees (`None`: `360/count`, a full turn). A partial pan
    /// (a few photos of a skyline) gives its own step.
    pub yaw_step_deg: Option<f64>,
}

impl GridRow {
    /// Yaw between neighbouring photos of the row, degrees.
    pub fn step_deg(&self) -> f64 {
        self.yaw_step_deg.unwrap_or(360.0 / self.count as f64)
    }
}

/// A capture grid: rows of pitch; image k of a row has yaw `yaw0 + k·step` (step `360/count`
/// unless given). Images are numbered row by row in the order the rows are given.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    pub rows: Vec<GridRow>,
}

impl Grid {
    /// Parses `"PITCH:COUNT[:YAW0[:STEP]],..."`, e.g. `"-30:8,0:12,30:8"`, or `"0:6:0:20"` for six
    /// photos 20° apart.
    pub fn parse(text: &str) -> Result<Self> {
        let bad = |reason: String| Error::BadGrid {
            text: text.to_string(),
            reason,
        };
        let mut rows = Vec::new();
        for tok in text.split(',').map(str::trim).filter(|t| !t.is_empty()) {
            let parts: Vec<&str> = tok.split(':').map(str::trim).collect();
            if parts.len() < 2 || parts.len() > 4 {
                return Err(bad(format!(
                    "row '{tok}' needs pitch:count, pitch:count:yaw0 or pitch:count:yaw0:step"
                )));
            }
            let num = |s: &str, what: &str| -> Result<f64> {
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| bad(format!("{what} '{s}' in row '{tok}' is not a number")))
            };
            let pitch_deg = num(parts[0], "pitch")?;
            if !(-90.0..=90.0).contains(&pitch_deg) {
                return Err(bad(format!("pitch {pitch_deg} is outside −90..90")));
            }
            let count: usize = parts[1]
                .parse()
                .ok()
                .filter(|&c| c > 0 && c <= 10_000)
                .ok_or_else(|| {
                    bad(format!(
                        "count '{}' in row '{tok}' must be a whole number ≥ 1",
                        parts[1]
                    ))
                })?;
            let yaw0_deg = if parts.len() >= 3 {
                num(parts[2], "yaw offset")?
            } else {
                0.0
            };
            if !(-360.0..=360.0).contains(&yaw0_deg) {
                return Err(bad(format!(
                    "yaw offset {} in row '{tok}' must be between −360 and 360",
                    crate::error::num(yaw0_deg)
                )));
            }
            let yaw_step_deg = if parts.len() == 4 {
                let st = num(parts[3], "yaw step")?;
                if !(st.abs() >= MIN_YAW_STEP_DEG && st.abs() <= 360.0) {
                    return Err(bad(format!(
                        "yaw step {} in row '{tok}' must be between −360 and 360, at least \
                         {MIN_YAW_STEP_DEG} either way",
                        crate::error::num(st)
                    )));
                }
                Some(st)
            } else {
                None
            };
            rows.push(GridRow {
                pitch_deg,
                count,
                yaw0_deg,
                yaw_step_deg,
            });
        }
        if rows.is_empty() {
            return Err(bad("no rows".into()));
        }
        Ok(Self { rows })
    }

    /// Total number of photos.
    pub fn count(&self) -> usize {
        self.rows.iter().map(|r| r.count).sum()
    }

    /// Yaw, pitch (degrees) of every photo, row by row.
    pub fn yaw_pitch_deg(&self) -> Vec<(f64, f64)> {
        self.rows
            .iter()
            .flat_map(|r| {
                (0..r.count).map(move |k| (r.yaw0_deg + k as f64 * r.step_deg(), r.pitch_deg))
            })
            .collect()
    }

    /// World→camera rotations of every photo (roll 0), row by row.
    pub fn rotations(&self) -> Vec<Quat> {
        self.yaw_pitch_deg()
            .into_iter()
            .map(|(y, p)| from_yaw_pitch_roll(y.to_radians(), p.to_radians(), 0.0))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_parses_and_numbers_row_by_row() {
        let g = Grid::parse("-30:8, 0:12:15,30:8").unwrap();
        assert_eq!(g.count(), 28);
        let yp = g.yaw_pitch_deg();
        assert_eq!(yp[8], (15.0, 0.0));
        assert_eq!(yp[9], (45.0, 0.0));
        assert_eq!(yp[27], (315.0, 30.0));
        // A partial pan: six photos 20° apart from −50°.
        let pan = Grid::parse("0:6:-50:20").unwrap().yaw_pitch_deg();
        assert!(Grid::parse("0:8:-360:0.1").is_ok());
        assert_eq!((pan[0], pan[5]), ((-50.0, 0.0), (50.0, 0.0)));
        for bad in [
            "",
            "0",
            "0:x",
            "a:3",
            "100:3",
            "0:0",
            "0:3:1:0",
            "0:3:1:2:5",
            "0:3:0:400",
            "0:8:1e308",
            "0:8:361",
            "0:8:0:1e-300",
            "0:8:0:-0.05",
        ] {
            assert!(Grid::parse(bad).is_err(), "{bad:?} should fail");
        }
    }
}
