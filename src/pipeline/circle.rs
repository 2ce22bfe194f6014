//! A circular fisheye's image circle for a run: given, found from the photos, or none; and the
//! photos' dark surround filled before any filter sees it ([`crate::imaging::circle`]).

use crate::cameras::CameraSet;
use crate::error::{Error, Result};
use crate::geometry::ImageCircle;
use crate::imaging::circle::{fill_outside, find_set_circle};
use crate::imaging::image::Plane;

/// How the image circle is chosen (`--circle`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum CircleChoice {
    /// Found from the photos' dark surround when they have one (the default).
    #[default]
    Find,
    /// None: the lens lights the whole frame.
    Off,
    /// Given, in the first photo's own pixels.
    Given(ImageCircle),
}

impl std::str::FromStr for CircleChoice {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || {
            Error::BadOption(format!(
                "circle '{s}': use auto (found from the photos), none (the lens lights the whole \
                 frame) or CX,CY,RADIUS in pixels of the first photo (e.g. 2999.5,1999.5,1950)"
            ))
        };
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Find),
            "none" | "off" => Ok(Self::Off),
            t => {
                let v: Vec<f64> = t
                    .split(',')
                    .map(|x| x.trim().parse::<f64>())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| bad())?;
                match v[..] {
                    [cx, cy, radius] if v.iter().all(|x| x.is_finite()) && radius > 0.0 => {
                        Ok(Self::Given(ImageCircle { cx, cy, radius }))
                    }
                    _ => Err(bad()),
                }
            }
        }
    }
}

/// The image circle of `lumas` (working copies, `scale` = working / photo pixels of the first)
/// by `choice`: a given one scaled to the working copies, or the one found in them.
pub fn choose_circle(lumas: &[Plane], choice: CircleChoice, scale: f64) -> Option<ImageCircle> {
    match choice {
        CircleChoice::Find => find_set_circle(lumas),
        CircleChoice::Off => None,
        CircleChoice::Given(c) => Some(c.scaled(scale)),
    }
}

/// Fills each plane's surround outside its camera's image circle in `cams` (same pixels), so
/// the band-pass filters make no edge at the rim that the correlation could align on.
pub fn fill_surrounds(lumas: &mut [Plane], cams: &CameraSet) {
    if let Some(c) = cams.intrinsics.circle {
        fill_surrounds_with(lumas, &c);
    }
}

/// [`fill_surrounds`] by `circle`, in the first plane's pixels (each other plane's at the same
/// offset from its own centre, as [`crate::cameras::CameraSet::intrinsics_of`] places it).
pub fn fill_surrounds_with(lumas: &mut [Plane], circle: &ImageCircle) {
    let Some((w0, h0)) = lumas.first().map(|p| (p.width as f64, p.height as f64)) else {
        return;
    };
    for p in lumas.iter_mut() {
        let c = ImageCircle {
            cx: circle.cx + (p.width as f64 - w0) / 2.0,
            cy: circle.cy + (p.height as f64 - h0) / 2.0,
            ..*circle
        };
        fill_outside(p, &c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_choices_and_says_what_is_wrong() {
        assert_eq!("auto".parse::<CircleChoice>().unwrap(), CircleChoice::Find);
        assert_eq!("none".parse::<CircleChoice>().unwrap(), CircleChoice::Off);
        assert_eq!(
            "10,20.5,30".parse::<CircleChoice>().unwrap(),
            CircleChoice::Given(ImageCircle {
                cx: 10.0,
                cy: 20.5,
                radius: 30.0
            })
        );
        for bad in ["", "1,2", "1,2,-3", "a,b,c", "1,2,nan"] {
            let e = bad.parse::<CircleChoice>().unwrap_err().to_string();
            assert!(e.contains("CX,CY,RADIUS"), "{bad}: {e}");
        }
    }
}
