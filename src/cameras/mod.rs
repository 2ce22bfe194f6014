//! `cameras.json`, the interchange file (input and output):
//! `{"intrinsics": {"f", "cx", "cy"}, "images": [{"name", "width", "height", "q": [w, x, y, z]}],
//!   "adjacency": [[i, j], ...]}`. `q` follows [`crate::geometry::rotation`] (world → camera). Unknown fields
//! are kept in `extra` and written back; output adds per-image and run statistics there.
//! Optional photometric fields ([`crate::photometric`]): per image `"gain": [r, g, b]`, and
//! `"vignetting": [β₁, β₂, β₃]` at the top level. `cx`, `cy` are for the first image's size; an image
//! of another size has its principal point at the same offset from its own centre
//! ([`Intrinsics::for_image`]). An entry may carry its own `"f"` (per-photo focal length, ours with
//! `--focal per-photo`, or a peer's such as OpenCV's) and `"cx"`, `"cy"`, which then override the
//! shared ones for that photo ([`CameraSet::intrinsics_of`]).

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::error::{Error, Result};
use crate::geometry::camera::Intrinsics;
use crate::geometry::rotation::{normalize, Quat};

/// One photo's entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraEntry {
    pub name: String,
    pub width: usize,
    pub height: usize,
    pub q: Quat,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

impl CameraEntry {
    /// The photometric gain per channel, if estimated (`"gain"`, a number or `[r, g, b]`).
    pub fn gain(&self) -> Option<[f64; 3]> {
        match self.extra.get("gain")? {
            Value::Number(n) => n.as_f64().map(|g| [g; 3]),
            v => serde_json::from_value::<[f64; 3]>(v.clone()).ok(),
        }
        .filter(|g| g.iter().all(|v| v.is_finite() && *v > 0.0))
    }

    /// Stores the gain per channel.
    pub fn set_gain(&mut self, g: [f64; 3]) {
        self.extra.insert("gain".into(), Value::from(g.to_vec()));
    }

    /// The photo's own focal length (`"f"`), if it has one.
    pub fn focal(&self) -> Option<f64> {
        self.extra
            .get("f")
            .and_then(Value::as_f64)
            .filter(|f| f.is_finite() && *f > 0.0)
    }

    /// Sets the photo's own focal length (`None`: the shared one applies), and drops an own
    /// principal point (ours is always the shared one).
    pub fn set_focal(&mut self, f: Option<f64>) {
        self.extra.remove("cx");
        self.extra.remove("cy");
        match f {
            Some(f) => self.extra.insert("f".into(), Value::from(f)),
            None => self.extra.remove("f"),
        };
    }
}

/// The whole camera set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraSet {
    pub intrinsics: Intrinsics,
    pub images: Vec<CameraEntry>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adjacency: Option<Vec<[usize; 2]>>,
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

impl CameraSet {
    /// Parses and validates (see [`CameraSet::validate`]). Syntax errors give line and column.
    pub fn from_json_str(text: &str) -> Result<Self> {
        let mut set: CameraSet =
            serde_json::from_str(text).map_err(|e| Error::Json(e.to_string()))?;
        set.validate()?;
        Ok(set)
    }

    /// Pretty JSON.
    pub fn to_json_string(&self) -> String {
        // Serialising plain structs and JSON values cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks intrinsics and image sizes; normalises non-unit quaternions (noting it in the entry's
    /// `"normalised": true`) and rejects zero or non-finite ones.
    pub fn validate(&mut self) -> Result<()> {
        self.intrinsics.validate()?;
        if self.images.is_empty() {
            return Err(Error::TooFewImages(0));
        }
        for e in &mut self.images {
            if e.width < 8 || e.height < 8 {
                return Err(Error::InvalidCameras(format!(
                    "image '{}' has size {}×{}; width and height must be at least 8",
                    e.name, e.width, e.height
                )));
            }
            self.intrinsics.validate_for_size(e.width, e.height)?;
            let n = e.q.iter().map(|v| v * v).sum::<f64>().sqrt();
            let q = normalize(e.q).ok_or_else(|| {
                Error::InvalidCameras(format!(
                    "image '{}' has quaternion {:?}, which is zero or not finite; give a rotation \
                     [w, x, y, z] such as [1, 0, 0, 0]",
                    e.name, e.q
                ))
            })?;
            if (n - 1.0).abs() > 1e-6 {
                e.q = q;
                e.extra.insert("normalised".into(), Value::Bool(true));
            }
        }
        Ok(())
    }

    /// The shared vignetting coefficients, if estimated (`"vignetting"`).
    pub fn vignetting(&self) -> Option<[f64; 3]> {
        serde_json::from_value::<[f64; 3]>(self.extra.get("vignetting")?.clone())
            .ok()
            .filter(|b| b.iter().all(|v| v.is_finite()))
    }

    /// Stores the vignetting coefficients.
    pub fn set_vignetting(&mut self, b: [f64; 3]) {
        self.extra
            .insert("vignetting".into(), Value::from(b.to_vec()));
    }

    /// `(width, height)` of every image, in order.
    pub fn sizes(&self) -> Vec<(usize, usize)> {
        self.images.iter().map(|e| (e.width, e.height)).collect()
    }

    /// The intrinsics of image `i`: the shared ones with the principal point for its own size (see
    /// [`Intrinsics::for_image`]), or the entry's own `"f"`, `"cx"`, `"cy"` where it has them.
    ///
    /// # Panics
    /// When `i` is out of range.
    pub fn intrinsics_of(&self, i: usize) -> Intrinsics {
        let (e0, e) = (&self.images[0], &self.images[i]);
        let mut k = self
            .intrinsics
            .for_image(e0.width, e0.height, e.width, e.height);
        if let Some(f) = e.focal() {
            k.f = f;
        }
        let get = |key: &str| e.extra.get(key).and_then(Value::as_f64);
        if let (Some(cx), Some(cy)) = (get("cx"), get("cy")) {
            if cx.is_finite() && cy.is_finite() {
                k.cx = cx;
                k.cy = cy;
            }
        }
        k
    }

    /// The same cameras for the photos resampled to `sizes` (one per image, in order): each
    /// image's focal length and principal point follow its own scale (`u' = s (u + ½) − ½` per
    /// axis, as [`Intrinsics::scaled`]), the shared intrinsics image 0's. Lens coefficients are
    /// on f-normalised coordinates and stay. (The page aligns reduced copies of the photos and
    /// reports cameras in the photos' own pixels.)
    pub fn rescaled(&self, sizes: &[(usize, usize)]) -> Result<CameraSet> {
        if sizes.len() != self.images.len() {
            return Err(Error::InvalidCameras(format!(
                "{} sizes were given for {} cameras; give one size per photo",
                sizes.len(),
                self.images.len()
            )));
        }
        let scale = |e: &CameraEntry, (w, h): (usize, usize)| {
            (w as f64 / e.width as f64, h as f64 / e.height as f64)
        };
        let fix = |k: &mut Intrinsics, (sx, sy): (f64, f64)| {
            k.f *= sx;
            k.cx = (k.cx + 0.5) * sx - 0.5;
            k.cy = (k.cy + 0.5) * sy - 0.5;
        };
        let mut out = self.clone();
        fix(&mut out.intrinsics, scale(&self.images[0], sizes[0]));
        for (e, &(w, h)) in out.images.iter_mut().zip(sizes) {
            let (sx, sy) = scale(e, (w, h));
            for (key, s) in [("f", sx), ("cx", sx), ("cy", sy)] {
                if let Some(v) = e.extra.get(key).and_then(Value::as_f64) {
                    let v = if key == "f" {
                        v * s
                    } else {
                        (v + 0.5) * s - 0.5
                    };
                    e.extra.insert(key.into(), Value::from(v));
                }
            }
            e.width = w;
            e.height = h;
        }
        Ok(out)
    }

    /// Image names in order.
    pub fn names(&self) -> Vec<String> {
        self.images.iter().map(|e| e.name.clone()).collect()
    }

    /// Quaternions in order.
    pub fn rotations(&self) -> Vec<Quat> {
        self.images.iter().map(|e| e.q).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"intrinsics": {"f": 500, "cx": 319.5, "cy": 239.5},
        "images": [{"name": "a.png", "width": 640, "height": 480, "q": [2, 0, 0, 0], "gain": 1.1},
                   {"name": "b.png", "width": 640, "height": 480, "q": [1, 0, 0.1, 0]}],
        "adjacency": [[0, 1]], "wall_s": 3.5}"#;

    #[test]
    fn parses_normalises_and_keeps_extra_fields() {
        let set = CameraSet::from_json_str(GOOD).unwrap();
        assert_eq!(set.images[0].q, [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(set.images[0].extra["normalised"], Value::Bool(true));
        assert_eq!(set.images[0].extra["gain"], 1.1);
        assert_eq!(set.extra["wall_s"], 3.5);
        assert_eq!(set.images[0].gain(), Some([1.1; 3]));
        assert_eq!(set.images[1].gain(), None);
        let mut again = CameraSet::from_json_str(&set.to_json_string()).unwrap();
        again.images[1].set_gain([0.9, 1.0, 1.2]);
        again.set_vignetting([-0.3, 0.01, 0.0]);
        let again = CameraSet::from_json_str(&again.to_json_string()).unwrap();
        assert_eq!(again.images[1].gain(), Some([0.9, 1.0, 1.2]));
        assert_eq!(again.vignetting(), Some([-0.3, 0.01, 0.0]));
        assert_eq!(again.adjacency, Some(vec![[0, 1]]));
    }

    #[test]
    fn rescaling_there_and_back_is_the_identity() {
        let mut set = CameraSet::from_json_str(GOOD).unwrap();
        set.images[1].extra.insert("f".into(), Value::from(510.0));
        let small = set.rescaled(&[(320, 240), (320, 240)]).unwrap();
        assert_eq!(small.intrinsics.f, 250.0);
        assert_eq!(small.intrinsics.cx, 159.5);
        assert_eq!(small.images[1].focal(), Some(255.0));
        assert_eq!(small.images[0].width, 320);
        let back = small.rescaled(&[(640, 480), (640, 480)]).unwrap();
        assert_eq!(back, set);
        assert!(set.rescaled(&[(320, 240)]).is_err());
    }

    #[test]
    fn bad_json_says_where() {
        let err = CameraSet::from_json_str("{\"intrinsics\": {\"f\": 1,\n \"cx\": }").unwrap_err();
        assert!(err.to_string().contains("line 2"), "{err}");
        let zero_q = GOOD.replace("[2, 0, 0, 0]", "[0, 0, 0, 0]");
        assert!(CameraSet::from_json_str(&zero_q)
            .unwrap_err()
            .to_string()
            .contains("a.png"));
        let neg_f = GOOD.replace("\"f\": 500", "\"f\": -5");
        assert!(CameraSet::from_json_str(&neg_f).is_err());
    }
}
