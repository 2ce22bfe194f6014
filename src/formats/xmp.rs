//! 360° photo metadata: Google's GPano XMP in a JPEG, so Google Photos, Facebook and panorama viewers
//! (Pannellum, Photo Sphere Viewer) show an equirectangular mosaic as a sphere.
//!
//! The XMP packet travels in an APP1 segment placed right after the JPEG's SOI marker:
//! `FF E1, length (2 bytes, big-endian, counting itself), "http://ns.adobe.com/xap/1.0/\0", packet`.
//! A partial sphere is cropped to its covered rows and columns; `CroppedAreaLeftPixels/TopPixels`
//! then say where the crop sits in the full `FullPanoWidthPixels × FullPanoHeightPixels` sphere
//! (full height = full width / 2), so viewers place it at its true longitude and latitude.

use crate::error::{Error, Result};
use crate::imaging::image::RgbaImage;

/// The XMP namespace header of an APP1 segment.
pub const XMP_HEADER: &[u8] = b"http://ns.adobe.com/xap/1.0/\0";

/// GPano fields (pixels of the full equirectangular sphere).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GPano {
    pub full_width: usize,
    pub full_height: usize,
    pub cropped_width: usize,
    pub cropped_height: usize,
    pub cropped_left: usize,
    pub cropped_top: usize,
    /// Compass heading of the full panorama's centre column, degrees in [0, 360).
    pub pose_heading_deg: f64,
}

impl GPano {
    /// Fields for an uncropped full sphere of `width × height`.
    pub fn full(width: usize, height: usize, pose_heading_deg: f64) -> Self {
        Self {
            full_width: width,
            full_height: height,
            cropped_width: width,
            cropped_height: height,
            cropped_left: 0,
            cropped_top: 0,
            pose_heading_deg,
        }
    }
}

/// The XMP packet (UTF-8 XML) carrying the GPano fields.
pub fn gpano_packet(g: &GPano) -> String {
    let heading = g.pose_heading_deg.rem_euclid(360.0);
    format!(
        "<?xpacket begin=\"\u{feff}\" id=\"W5M0MpCehiHzreSzNTczkc9d\"?>\n\
<x:xmpmeta xmlns:x=\"adobe:ns:meta/\" x:xmptk=\"spheremosaic\">\n\
 <rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\">\n\
  <rdf:Description rdf:about=\"\" xmlns:GPano=\"http://ns.google.com/photos/1.0/panorama/\">\n\
   <GPano:ProjectionType>equirectangular</GPano:ProjectionType>\n\
   <GPano:UsePanoramaViewer>True</GPano:UsePanoramaViewer>\n\
   <GPano:FullPanoWidthPixels>{}</GPano:FullPanoWidthPixels>\n\
   <GPano:FullPanoHeightPixels>{}</GPano:FullPanoHeightPixels>\n\
   <GPano:CroppedAreaImageWidthPixels>{}</GPano:CroppedAreaImageWidthPixels>\n\
   <GPano:CroppedAreaImageHeightPixels>{}</GPano:CroppedAreaImageHeightPixels>\n\
   <GPano:CroppedAreaLeftPixels>{}</GPano:CroppedAreaLeftPixels>\n\
   <GPano:CroppedAreaTopPixels>{}</GPano:CroppedAreaTopPixels>\n\
   <GPano:PoseHeadingDegrees>{:.1}</GPano:PoseHeadingDegrees>\n\
  </rdf:Description>\n\
 </rdf:RDF>\n\
</x:xmpmeta>\n\
<?xpacket end=\"w\"?>",
        g.full_width,
        g.full_height,
        g.cropped_width,
        g.cropped_height,
        g.cropped_left,
        g.cropped_top,
        heading
    )
}

/// Reads the GPano fields back from a packet (element or attribute form); `None` when a field is
/// missing.
pub fn parse_gpano(packet: &str) -> Option<GPano> {
    let field = |name: &str| -> Option<String> {
        let open = format!("<GPano:{name}>");
        if let Some(i) = packet.find(&open) {
            let rest = &packet[i + open.len()..];
            let end = rest.find('<')?;
            return Some(rest[..end].trim().to_string());
        }
        let attr = format!("GPano:{name}=\"");
        let i = packet.find(&attr)?;
        let rest = &packet[i + attr.len()..];
        Some(rest[..rest.find('"')?].to_string())
    };
    let num = |name: &str| field(name)?.parse::<usize>().ok();
    if field("ProjectionType")? != "equirectangular" {
        return None;
    }
    Some(GPano {
        full_width: num("FullPanoWidthPixels")?,
        full_height: num("FullPanoHeightPixels")?,
        cropped_width: num("CroppedAreaImageWidthPixels")?,
        cropped_height: num("CroppedAreaImageHeightPixels")?,
        cropped_left: num("CroppedAreaLeftPixels")?,
        cropped_top: num("CroppedAreaTopPixels")?,
        pose_heading_deg: field("PoseHeadingDegrees")
            .and_then(|s| s.parse().ok())
            .unwrap_or(0.0),
    })
}

/// Inserts an APP1 XMP segment carrying `packet` right after the SOI marker of `jpeg` (after the
/// JFIF APP0 segment when there is one, since JFIF wants APP0 first).
pub fn insert_xmp(jpeg: &[u8], packet: &str) -> Result<Vec<u8>> {
    if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
        return Err(Error::BadOption(
            "cannot add XMP: the data is not a JPEG (no SOI marker)".into(),
        ));
    }
    let len = 2 + XMP_HEADER.len() + packet.len();
    if len > 0xFFFF {
        return Err(Error::BadOption(format!(
            "XMP packet of {} bytes does not fit one APP1 segment (64 KiB)",
            packet.len()
        )));
    }
    let mut at = 2;
    if jpeg.len() >= 6 && jpeg[2] == 0xFF && jpeg[3] == 0xE0 {
        at = (4 + (((jpeg[4] as usize) << 8) | jpeg[5] as usize)).min(jpeg.len());
    }
    let mut out = Vec::with_capacity(jpeg.len() + len + 2);
    out.extend_from_slice(&jpeg[..at]);
    out.extend_from_slice(&[0xFF, 0xE1, (len >> 8) as u8, (len & 0xFF) as u8]);
    out.extend_from_slice(XMP_HEADER);
    out.extend_from_slice(packet.as_bytes());
    out.extend_from_slice(&jpeg[at..]);
    Ok(out)
}

/// The first XMP packet found in the JPEG's APP1 segments (walks the marker segments up to SOS).
pub fn read_xmp(jpeg: &[u8]) -> Option<String> {
    if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
        return None;
    }
    let mut i = 2;
    while i + 4 <= jpeg.len() {
        if jpeg[i] != 0xFF {
            return None;
        }
        let marker = jpeg[i + 1];
        if marker == 0xDA || marker == 0xD9 {
            return None;
        }
        let len = ((jpeg[i + 2] as usize) << 8) | jpeg[i + 3] as usize;
        let body = jpeg.get(i + 4..i + 2 + len)?;
        if marker == 0xE1 && body.starts_with(XMP_HEADER) {
            return String::from_utf8(body[XMP_HEADER.len()..].to_vec()).ok();
        }
        i += 2 + len;
    }
    None
}

/// Crops a full-sphere equirectangular mosaic (`W × H`, transparent where uncovered) to the
/// bounding box of its covered pixels (alpha > 0), widened to even sizes, and returns the crop with
/// its GPano fields. A mosaic with nothing covered, or covering everything, is returned whole.
pub fn crop_to_coverage(pano: &RgbaImage, pose_heading_deg: f64) -> (RgbaImage, GPano) {
    let g = covered_box(pano, pose_heading_deg);
    let (w, x0, x1) = (pano.width, g.cropped_left, g.cropped_left + g.cropped_width);
    let mut data = Vec::with_capacity(g.cropped_width * g.cropped_height * 4);
    for y in g.cropped_top..g.cropped_top + g.cropped_height {
        data.extend_from_slice(&pano.data[(y * w + x0) * 4..(y * w + x1) * 4]);
    }
    let crop = RgbaImage {
        width: g.cropped_width,
        height: g.cropped_height,
        data,
    };
    (crop, g)
}

/// [`crop_to_coverage`] in place: the crop's rows are moved to the front of `pano`'s buffer, so a
/// mosaic of hundreds of MB is never held twice.
pub fn crop_to_coverage_owned(mut pano: RgbaImage, pose_heading_deg: f64) -> (RgbaImage, GPano) {
    let g = covered_box(&pano, pose_heading_deg);
    let (w, cw) = (pano.width, g.cropped_width);
    for (k, y) in (g.cropped_top..g.cropped_top + g.cropped_height).enumerate() {
        // Row k's destination starts at or before its source: the forward copy never overwrites
        // a row still to be moved.
        let src = (y * w + g.cropped_left) * 4;
        pano.data.copy_within(src..src + cw * 4, k * cw * 4);
    }
    pano.data.truncate(cw * g.cropped_height * 4);
    pano.width = cw;
    pano.height = g.cropped_height;
    (pano, g)
}

/// The GPano fields of `pano`'s covered bounding box, widened to even sizes (the whole mosaic
/// when nothing, or everything, is covered).
fn covered_box(pano: &RgbaImage, pose_heading_deg: f64) -> GPano {
    let (w, h) = (pano.width, pano.height);
    let (mut x0, mut x1, mut y0, mut y1) = (w, 0, h, 0);
    for (y, row) in pano.data.chunks_exact(w.max(1) * 4).enumerate() {
        let Some(first) = row.chunks_exact(4).position(|p| p[3] > 0) else {
            continue;
        };
        let last = row.chunks_exact(4).rposition(|p| p[3] > 0).unwrap_or(first);
        x0 = x0.min(first);
        x1 = x1.max(last + 1);
        y0 = y0.min(y);
        y1 = y + 1;
    }
    if x0 >= x1 || y0 >= y1 {
        return GPano::full(w, h, pose_heading_deg);
    }
    let even = |a: &mut usize, b: &mut usize, n: usize| {
        if (*b - *a) % 2 == 1 {
            if *b < n {
                *b += 1;
            } else if *a > 0 {
                *a -= 1;
            }
        }
    };
    even(&mut x0, &mut x1, w);
    even(&mut y0, &mut y1, h);
    GPano {
        full_width: w,
        full_height: h,
        cropped_width: x1 - x0,
        cropped_height: y1 - y0,
        cropped_left: x0,
        cropped_top: y0,
        pose_heading_deg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn partial_pano() -> RgbaImage {
        let (w, h) = (64, 32);
        let mut data = vec![0u8; w * h * 4];
        for y in 9..20 {
            for x in 5..40 {
                data[(y * w + x) * 4..][..4].copy_from_slice(&[200, (x * 4) as u8, 50, 255]);
            }
        }
        RgbaImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn crop_is_even_and_placed() {
        let (c, g) = crop_to_coverage(&partial_pano(), 10.0);
        assert_eq!((g.full_width, g.full_height), (64, 32));
        assert_eq!((g.cropped_left, g.cropped_top), (5, 9));
        assert_eq!((g.cropped_width, g.cropped_height), (36, 12));
        assert_eq!((c.width, c.height), (36, 12));
        assert_eq!(c.data[3], 255);
    }

    #[test]
    fn the_crop_in_place_is_the_copied_crop() {
        let (copied, g) = crop_to_coverage(&partial_pano(), 10.0);
        let (moved, g2) = crop_to_coverage_owned(partial_pano(), 10.0);
        assert_eq!(g, g2);
        assert_eq!((moved.width, moved.height), (copied.width, copied.height));
        assert_eq!(moved.data, copied.data);
        // Nothing covered: the whole mosaic, as the copying crop.
        let empty = RgbaImage {
            width: 8,
            height: 4,
            data: vec![0; 128],
        };
        let (whole, g3) = crop_to_coverage_owned(empty, 0.0);
        assert_eq!((whole.width, whole.height, g3.cropped_width), (8, 4, 8));
    }

    #[test]
    fn packet_round_trips_and_bad_jpeg_is_an_error() {
        let g = GPano {
            full_width: 8192,
            full_height: 4096,
            cropped_width: 8000,
            cropped_height: 2000,
            cropped_left: 100,
            cropped_top: 1000,
            pose_heading_deg: 370.0,
        };
        let back = parse_gpano(&gpano_packet(&g)).unwrap();
        assert_eq!(back.cropped_top, 1000);
        assert!((back.pose_heading_deg - 10.0).abs() < 1e-9);
        assert!(insert_xmp(b"not a jpeg", "x").is_err());
        assert!(read_xmp(b"\xFF\xD8\xFF").is_none());
    }
}
