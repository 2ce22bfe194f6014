//! The decoder's limits under hostile bytes (issue 19): random bytes, and small valid PNGs and
//! JPEGs with bytes flipped, cut short, or with their header's width and height rewritten (the
//! PNG's CRC fixed, so the header is believed), never panic, never take long, and never allocate
//! more than the limits allow — whatever size the header claims. Peak memory is measured by a
//! counting allocator, so this file holds one test (no other test allocates meanwhile).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

mod hostile_support;

use hostile_support::claim_size;
use spheremosaic::imaging::RgbaImage;
use spheremosaic::pipeline::codec::{decode_image_within, encode_jpeg_with_gpano, DecodeLimits};

/// The system allocator, counting the bytes live and their peak.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded unchanged to `System`, which upholds `GlobalAlloc`'s contract;
// the counters only observe sizes and never touch the memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let p = System.alloc(l);
        if !p.is_null() {
            let now = LIVE.fetch_add(l.size(), Ordering::Relaxed) + l.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l);
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// Small limits, so the bound is checked in milliseconds: 512 pixels a side, 0.25 Mpixel.
const LIMITS: DecodeLimits = DecodeLimits {
    max_side: 512,
    max_pixels: 1 << 18,
};

fn photo(w: usize, h: usize) -> RgbaImage {
    let mut data = vec![255u8; w * h * 4];
    for (k, px) in data.chunks_exact_mut(4).enumerate() {
        px[0] = (k * 7 % 251) as u8;
        px[1] = (k / w * 3 % 253) as u8;
    }
    RgbaImage {
        width: w,
        height: h,
        data,
    }
}

fn png_bytes(img: &RgbaImage) -> Vec<u8> {
    let mut out = Vec::new();
    image::RgbaImage::from_raw(img.width as u32, img.height as u32, img.data.clone())
        .unwrap()
        .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .unwrap();
    out
}

fn jpeg_bytes(img: &RgbaImage) -> Vec<u8> {
    let g = spheremosaic::formats::xmp::GPano {
        full_width: img.width,
        full_height: img.width / 2,
        cropped_width: img.width,
        cropped_height: img.height,
        cropped_left: 0,
        cropped_top: 0,
        pose_heading_deg: 0.0,
    };
    encode_jpeg_with_gpano(img, &g, 85).unwrap()
}

#[derive(Clone, Debug)]
enum Case {
    Random(Vec<u8>),
    Mutated {
        jpeg: bool,
        flips: Vec<(usize, u8)>,
        cut: Option<usize>,
        claim: Option<(u32, u32)>,
    },
}

fn cases() -> impl Strategy<Value = Case> {
    let side = prop_oneof![1u32..600, 600u32..70_000, Just(u32::MAX), Just(65535u32)];
    prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..1500).prop_map(Case::Random),
        (
            any::<bool>(),
            proptest::collection::vec((any::<usize>(), any::<u8>()), 0..6),
            proptest::option::of(any::<usize>()),
            proptest::option::of((side.clone(), side)),
        )
            .prop_map(|(jpeg, flips, cut, claim)| Case::Mutated {
                jpeg,
                flips,
                cut,
                claim
            }),
    ]
}

#[test]
fn decoder_never_panics_hangs_or_exceeds_its_memory_bound() {
    let img = photo(96, 64);
    let (png, jpeg) = (png_bytes(&img), jpeg_bytes(&img));
    // The bound: what the decoder may allocate, plus the RGBA result and one copy of it (the
    // orientation), plus slack for the decoder's small tables.
    let bound = LIMITS.max_alloc() as usize + 2 * 4 * LIMITS.max_pixels as usize + (4 << 20);
    let (slowest, peak_seen, decoded) = (
        Cell::new(Duration::ZERO),
        Cell::new(0usize),
        Cell::new(0usize),
    );
    let mut runner = TestRunner::new(Config {
        cases: 3000,
        ..Config::default()
    });
    runner
        .run(&cases(), |case| {
            let bytes = match case {
                Case::Random(b) => b,
                Case::Mutated {
                    jpeg: j,
                    flips,
                    cut,
                    claim,
                } => {
                    let mut b = if j { jpeg.clone() } else { png.clone() };
                    if let Some((w, h)) = claim {
                        claim_size(&mut b, w, h);
                    }
                    let n = b.len();
                    for (i, v) in flips {
                        b[i % n] = v;
                    }
                    if let Some(c) = cut {
                        b.truncate(c % (n + 1));
                    }
                    b
                }
            };
            let base = LIVE.load(Ordering::Relaxed);
            PEAK.store(base, Ordering::Relaxed);
            let t = Instant::now();
            let out = decode_image_within("fuzz", &bytes, LIMITS);
            let dt = t.elapsed();
            let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base);
            slowest.set(slowest.get().max(dt));
            peak_seen.set(peak_seen.get().max(peak));
            prop_assert!(peak <= bound, "allocated {peak} bytes (bound {bound})");
            prop_assert!(dt < Duration::from_secs(5), "took {dt:?}");
            match out {
                Ok(im) => {
                    decoded.set(decoded.get() + 1);
                    prop_assert!(im.width as u64 * im.height as u64 <= LIMITS.max_pixels);
                    prop_assert_eq!(im.data.len(), im.width * im.height * 4);
                }
                Err(e) => prop_assert!(e.to_string().contains("fuzz"), "{e}"),
            }
            Ok(())
        })
        .unwrap();
    println!(
        "decoder fuzz: 3000 cases, {} decoded, peak {} KiB (bound {} KiB), slowest {:?}",
        decoded.get(),
        peak_seen.get() >> 10,
        bound >> 10,
        slowest.get()
    );
    // Some mutated files must still decode, or the cases only test the refusals.
    assert!(decoded.get() > 50, "only {} cases decoded", decoded.get());
}
