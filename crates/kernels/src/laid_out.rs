//! Convolution weights laid out for acting (`acting::pack`), kept for the weight
//! tensors acting meets again: an
//! acting forward pass runs on the same weights frame after frame, and laying them out anew
//! every frame took a large share of each pass, larger still at 64 px.
//!
//! A weight's first frame runs the direct kernel (`acting::pack_once`); met again, its layer
//! is laid out anew for the kernel that sums it best (`acting::pack`: Winograd's for the
//! paper's conv2-5), whose layout costs more than a frame saves. An e2e step's new weights are
//! met once; frozen ones every frame. The two kernels' floats differ within rounding, and the
//! order is a function of the calls, so a seed still fixes a run.
//!
//! An entry keeps a handle on its weight tensor. Flex's storage is copy-on-write behind an
//! `Arc`, so while the handle lives the buffer can be neither changed in place nor freed and
//! its address given to another tensor: the address and length name the values exactly. A
//! trained layer's new weights are a new buffer, and miss.

use std::sync::{Arc, Mutex};

use burn::backend::flex::FlexTensor;

use super::acting::{self, Weights};
use super::conv::Geometry;

/// Entries kept, the most recently used last: one network's five convolutions, with room for
/// the weights a training step replaced them with.
const CAPACITY: usize = 8;

struct Entry {
    /// Keeps the buffer's values and address fixed (see the module's docs).
    _tensor: FlexTensor,
    key: (usize, usize, [usize; 4]),
    wt: Arc<Weights>,
}

static CACHE: Mutex<Vec<Entry>> = Mutex::new(Vec::new());

/// `weight`, contiguous f32 of the shape `g` says, in the acting kernel's blocks: laid out once, then
/// taken from the cache while the tensor lives.
pub fn weight(weight: &FlexTensor, values: &[f32], g: &Geometry) -> Arc<Weights> {
    let key = (
        values.as_ptr() as usize,
        values.len(),
        [g.c_out, g.c_in, g.kh, g.kw],
    );
    // A poisoned lock only means a panic elsewhere while it was held: the entries are whole.
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(i) = cache.iter().position(|e| e.key == key) {
        let e = cache.remove(i);
        let mut wt = e.wt.clone();
        cache.push(e);
        drop(cache);
        // Met again: weights acting reads frame after frame, worth the best layout and
        // huge pages (`heap` says why).
        if acting::worth_repacking(g, &wt) {
            wt = Arc::new(acting::pack(g, values));
            let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(e) = cache.iter_mut().find(|e| e.key == key) {
                e.wt = wt.clone();
            }
        }
        super::heap::back_with_huge_pages(wt.floats());
        return wt;
    }
    drop(cache);
    let wt = Arc::new(acting::pack_once(g, values));
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    // Another thread may have laid the same weight out meanwhile.
    if cache.iter().any(|e| e.key == key) {
        return wt;
    }
    if cache.len() >= CAPACITY {
        cache.remove(0);
    }
    cache.push(Entry {
        _tensor: weight.clone(),
        key,
        wt: wt.clone(),
    });
    wt
}

/// How many weights the cache holds (for the tests).
#[cfg(test)]
pub fn held() -> usize {
    CACHE.lock().map_or(0, |c| c.len())
}

#[cfg(test)]
mod tests {
    use burn::backend::ops::FloatTensorOps;
    use burn::backend::Flex;
    use burn::tensor::TensorData;

    use super::super::conv::{tests::data, Geometry};
    use super::super::flex::{ConvParams, FastConv};
    use super::*;

    fn flex(values: Vec<f32>, shape: [usize; 4]) -> FlexTensor {
        FlexTensor::from_data(TensorData::new(values, shape.to_vec()))
    }

    fn values(t: FlexTensor) -> Vec<f32> {
        t.into_data().try_into_vec::<f32>().unwrap()
    }

    /// A weight met once is laid out for the direct kernel, met again for Winograd's where
    /// its layer takes it, and kept so from then on.
    #[test]
    fn a_weight_met_again_is_laid_out_for_its_best_kernel() {
        let ws = [64, 64, 3, 3];
        let g = Geometry::new([1, 64, 9, 9], ws, [1, 1], [1, 1]).unwrap();
        let w = flex(data(64 * 64 * 9, 0.4), ws);
        let first = weight(&w, w.as_slice::<f32>().unwrap(), &g);
        assert!(matches!(*first, Weights::Direct(_)), "the first frame");
        let second = weight(&w, w.as_slice::<f32>().unwrap(), &g);
        assert!(matches!(*second, Weights::Winograd(_)), "met again");
        let again = weight(&w, w.as_slice::<f32>().unwrap(), &g);
        assert!(Arc::ptr_eq(&second, &again), "laid out once more");
    }

    /// A frame through a layer on its cached weights gives the floats of weights laid out
    /// afresh; a weight changed where it lies, as an optimiser step on a tensor nobody else
    /// holds would change it, is laid out again, not taken from the cache.
    #[test]
    fn cached_weights_give_fresh_ones_floats_and_never_stale_ones() {
        let (xs, ws) = ([1, 8, 9, 9], [24, 8, 3, 3]);
        let g = Geometry::new(xs, ws, [1, 1], [1, 1]).unwrap();
        let (x, w, b) = (data(8 * 81, 0.3), data(24 * 72, 0.9), data(24, 1.1));
        let params = ConvParams {
            stride: [1, 1],
            pad: [1, 1],
            relu: true,
        };
        let run = |weight: &FlexTensor| {
            values(Flex::navrl_conv2d(
                flex(x.clone(), xs),
                weight.clone(),
                FlexTensor::from_data(TensorData::new(b.clone(), vec![24])),
                params,
            ))
        };
        let weight = flex(w.clone(), ws);
        // What the same kernel gives on weights laid out afresh (its floats are the batch
        // path's within rounding: `direct`'s test).
        let fresh = |w: &[f32]| acting::forward(&g, &x, &acting::pack(&g, w), &b, true, 1);
        let want = fresh(&w);
        assert!(run(&weight) == want && run(&weight) == want);
        assert!(held() >= 1);
        // Only the cache holds the buffer besides `weight`: without its handle the add would
        // run in place, at the address the cache knows.
        let moved = Flex::float_add_scalar(weight, 0.5.into());
        let w2: Vec<f32> = w.iter().map(|v| v + 0.5).collect();
        assert!(run(&moved) == fresh(&w2));
    }
}
