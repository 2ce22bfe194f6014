//! An alignment split over replicas (`Aligner::set_split`, what the page's Web Workers run) gives
//! the cameras of the unsplit alignment, bit for bit. Replicas are threads here, exchanging
//! through a barrier.

use std::sync::{Arc, Barrier, Mutex};

use spheremosaic::align::{AlignOptions, Aligner, Exchange};
use spheremosaic::cameras::CameraSet;
use spheremosaic::graph::Grid;
use spheremosaic::imaging::Plane;
use spheremosaic::synth::{synth_set, ProceduralScene, SynthOptions, SynthSet};
use spheremosaic::Result;

/// Replicas meet at a barrier twice per exchange: once when every slot is written, once when every
/// replica has read them all (so nobody overwrites a slot another still reads).
struct ThreadExchange {
    index: usize,
    slots: Arc<Mutex<Vec<Vec<f64>>>>,
    barrier: Arc<Barrier>,
}

impl Exchange for ThreadExchange {
    fn exchange(&mut self, mine: Vec<f64>) -> Result<Vec<Vec<f64>>> {
        self.slots.lock().unwrap()[self.index] = mine;
        self.barrier.wait();
        let all = self.slots.lock().unwrap().clone();
        self.barrier.wait();
        Ok(all)
    }
}

fn set() -> SynthSet {
    let grid = Grid::parse("-25:6,25:6").unwrap();
    let o = SynthOptions {
        width: 240,
        height: 180,
        hfov_deg: 80.0,
        roll_jitter_deg: 2.0,
        init_rot_deg: 2.0,
        init_f_pct: 3.0,
        seed: 5,
        ..Default::default()
    };
    synth_set(&ProceduralScene { seed: 3 }, &grid, &o).unwrap()
}

fn lumas(s: &SynthSet) -> Vec<Plane> {
    s.images.iter().map(|i| i.luminance()).collect()
}

fn align(s: &SynthSet, split: Option<(usize, usize, Box<dyn Exchange>)>) -> (CameraSet, u64) {
    let mut al = Aligner::new(lumas(s), &s.init, AlignOptions::default()).unwrap();
    if let Some((i, n, ex)) = split {
        al.set_split(i, n, ex).unwrap();
    }
    al.run(|_| true).unwrap();
    let terms = al.cameras().report.terms_evaluated.unwrap();
    (al.cameras(), terms)
}

#[test]
fn three_replicas_reach_the_unsplit_cameras_exactly() {
    let s = Arc::new(set());
    let (whole, terms) = align(&s, None);
    let n = 3;
    let slots = Arc::new(Mutex::new(vec![Vec::new(); n]));
    let barrier = Arc::new(Barrier::new(n));
    let handles: Vec<_> = (0..n)
        .map(|index| {
            let (s, slots, barrier) = (s.clone(), slots.clone(), barrier.clone());
            std::thread::spawn(move || {
                let ex = ThreadExchange {
                    index,
                    slots,
                    barrier,
                };
                align(&s, Some((index, n, Box::new(ex))))
            })
        })
        .collect();
    for h in handles {
        let (cams, t) = h.join().unwrap();
        assert_eq!(t, terms, "same terms evaluated");
        assert_eq!(cams.intrinsics, whole.intrinsics);
        for (a, b) in cams.images.iter().zip(&whole.images) {
            assert_eq!(a.q, b.q, "{}", a.name);
        }
    }
    // The sums did go through the exchange: every replica sent its share (a third of the pairs).
    let slots = slots.lock().unwrap();
    let pairs = whole.adjacency.as_ref().unwrap().len();
    for (i, x) in slots.iter().enumerate() {
        let mine = (pairs + n - 1 - i) / n;
        assert_eq!(
            x.len(),
            mine * 2 * spheremosaic::correlation::DirectionSums::FLAT_LEN
        );
    }
}

#[test]
fn a_replica_that_does_not_exist_is_an_error() {
    let s = set();
    let mut al = Aligner::new(lumas(&s), &s.init, AlignOptions::default()).unwrap();
    struct Never;
    impl Exchange for Never {
        fn exchange(&mut self, _: Vec<f64>) -> Result<Vec<Vec<f64>>> {
            unreachable!()
        }
    }
    assert!(al.set_split(2, 2, Box::new(Never)).is_err());
    assert!(al.set_split(0, 0, Box::new(Never)).is_err());
}
