//! Prioritized experience replay (Schaul et al. 2016, proportional variant).
//!
//! Frames are stored once, as u8, in a ring; a transition refers to its state's frame and to
//! the next frame of the same episode (none for a crash). Each frame may carry the frozen
//! trunk's output (f32), so a lastK learner never recomputes it, and the meta phase's
//! auxiliary depth target. Sampling is stratified over
//! `batch` equal segments of the total priority and fills a reusable [`Batch`].

use rand::Rng;

use super::sum_tree::SumTree;

pub type FrameId = u32;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub state: FrameId,
    pub action: u16,
    pub reward: f32,
    /// The next frame; None when the episode ended (a crash), so the target is the reward.
    pub next: Option<FrameId>,
}

/// A sampled mini-batch; its vectors are reused from one sample to the next.
#[derive(Debug, Default, Clone)]
pub struct Batch {
    pub slots: Vec<usize>,
    /// Each slot's write stamp when sampled: a priority update skips a slot rewritten since
    /// (a step trained in the background while the drones kept storing).
    pub stamps: Vec<u64>,
    pub weights: Vec<f32>,
    pub actions: Vec<u16>,
    pub rewards: Vec<f32>,
    /// 1 where the transition has a next state, 0 for terminal ones.
    pub not_done: Vec<f32>,
    /// The frames, when the replay keeps no features (else empty: see [`Replay::sample`]).
    pub states: Vec<u8>,
    pub next_states: Vec<u8>,
    pub features: Vec<f32>,
    pub next_features: Vec<f32>,
    /// The states' auxiliary depth targets (`aux_dim` each).
    pub aux: Vec<f32>,
}

impl Batch {
    pub fn len(&self) -> usize {
        self.actions.len()
    }
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Samples `range` as a batch of their own (what training reads; no slots or stamps).
    pub fn rows(&self, range: std::ops::Range<usize>) -> Batch {
        let n = self.len().max(1);
        // Every per-sample column holds the same number of values per sample.
        fn cut<T: Clone>(v: &[T], r: &std::ops::Range<usize>, n: usize) -> Vec<T> {
            v[r.start * v.len() / n..r.end * v.len() / n].to_vec()
        }
        Batch {
            slots: vec![],
            stamps: vec![],
            weights: cut(&self.weights, &range, n),
            actions: cut(&self.actions, &range, n),
            rewards: cut(&self.rewards, &range, n),
            not_done: cut(&self.not_done, &range, n),
            states: cut(&self.states, &range, n),
            next_states: cut(&self.next_states, &range, n),
            features: cut(&self.features, &range, n),
            next_features: cut(&self.next_features, &range, n),
            aux: cut(&self.aux, &range, n),
        }
    }
}

#[derive(Debug, Clone)]
pub struct ReplayConfig {
    pub capacity: usize,
    pub frame_bytes: usize,
    /// Width of cached features per frame (0 = none).
    pub feature_dim: usize,
    /// Width of the auxiliary depth target per frame (0 = none).
    pub aux_dim: usize,
    /// Frames that may be alive beyond the transitions (one current frame per drone).
    pub streams: usize,
    pub alpha: f32,
    pub eps: f32,
}

/// f32 values kept beside each frame: a ring slot per frame slot, and the copies that pinned
/// frames keep.
#[derive(Debug, Clone)]
struct FrameFloats {
    dim: usize,
    ring: Vec<f32>,
    pinned: Vec<f32>,
}

impl FrameFloats {
    fn new(dim: usize, slots: usize) -> Self {
        FrameFloats {
            dim,
            ring: vec![0.0; slots * dim],
            pinned: vec![],
        }
    }

    fn put(&mut self, slot: usize, v: Option<&[f32]>, what: &str) {
        if let Some(v) = v {
            let d = self.dim;
            assert_eq!(v.len(), d, "{what} size");
            self.ring[slot * d..(slot + 1) * d].copy_from_slice(v);
        }
    }

    fn get(&self, (pinned, i): (bool, usize)) -> &[f32] {
        let store = if pinned { &self.pinned } else { &self.ring };
        &store[i * self.dim..(i + 1) * self.dim]
    }

    fn pin(&mut self, slot: usize) {
        let d = self.dim;
        self.pinned
            .extend_from_slice(&self.ring[slot * d..(slot + 1) * d]);
    }
}

pub struct Replay {
    cfg: ReplayConfig,
    frames: Vec<u8>,
    features: FrameFloats,
    aux: FrameFloats,
    frame_slots: usize,
    next_frame: u64,
    /// Frames of pinned transitions, copied out of the ring so they outlive it.
    pinned_frames: Vec<u8>,
    transitions: Vec<Transition>,
    /// Per slot, the number of writes to the replay when it was last written (0: never).
    written: Vec<u64>,
    writes: u64,
    /// Transitions an operator supplied: never overwritten (SPEC section 8).
    pinned: usize,
    next_slot: usize,
    len: usize,
    tree: SumTree,
    max_priority: f64,
}

impl Replay {
    pub fn new(cfg: ReplayConfig) -> Self {
        // Every live transition's frames must still be in the ring: one frame per transition
        // plus the drones' current frames (and slack for the episode starts in between).
        let frame_slots = cfg.capacity + 2 * cfg.streams + 2;
        Replay {
            frames: vec![0; frame_slots * cfg.frame_bytes],
            features: FrameFloats::new(cfg.feature_dim, frame_slots),
            aux: FrameFloats::new(cfg.aux_dim, frame_slots),
            frame_slots,
            next_frame: 0,
            pinned_frames: vec![],
            transitions: Vec::with_capacity(cfg.capacity),
            written: vec![0; cfg.capacity],
            writes: 0,
            pinned: 0,
            next_slot: 0,
            len: 0,
            tree: SumTree::new(cfg.capacity),
            max_priority: 1.0,
            cfg,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Expert transitions held (never evicted).
    pub fn pinned(&self) -> usize {
        self.pinned
    }

    pub fn capacity(&self) -> usize {
        self.cfg.capacity
    }

    /// Bytes the replay holds per transition: its frame, features, depth target and record.
    pub fn bytes_per_transition(&self) -> usize {
        self.cfg.frame_bytes
            + 4 * (self.cfg.feature_dim + self.cfg.aux_dim)
            + std::mem::size_of::<Transition>()
            + 2 * 8
    }

    /// Stores a frame (with its trunk features when cached, and its auxiliary depth target
    /// when learnt) and returns its id.
    pub fn add_frame(
        &mut self,
        frame: &[u8],
        features: Option<&[f32]>,
        aux: Option<&[f32]>,
    ) -> FrameId {
        assert_eq!(frame.len(), self.cfg.frame_bytes, "frame size");
        let slot = (self.next_frame % self.frame_slots as u64) as usize;
        self.next_frame += 1;
        let fb = self.cfg.frame_bytes;
        self.frames[slot * fb..(slot + 1) * fb].copy_from_slice(frame);
        self.features.put(slot, features, "feature");
        self.aux.put(slot, aux, "depth target");
        slot as FrameId
    }

    /// Frame ids at or past the ring's size name pinned frames: (pinned, index in its store).
    fn locate(&self, id: FrameId) -> (bool, usize) {
        match (id as usize).checked_sub(self.frame_slots) {
            Some(k) => (true, k),
            None => (false, id as usize),
        }
    }

    pub fn frame(&self, id: FrameId) -> &[u8] {
        let fb = self.cfg.frame_bytes;
        let (pinned, i) = self.locate(id);
        let store = if pinned {
            &self.pinned_frames
        } else {
            &self.frames
        };
        &store[i * fb..(i + 1) * fb]
    }

    pub fn features(&self, id: FrameId) -> &[f32] {
        self.features.get(self.locate(id))
    }

    pub fn aux(&self, id: FrameId) -> &[f32] {
        self.aux.get(self.locate(id))
    }

    fn copy_to_pinned(&mut self, id: FrameId) -> FrameId {
        if id as usize >= self.frame_slots {
            return id;
        }
        let k = self.pinned_frames.len() / self.cfg.frame_bytes.max(1);
        let frame = self.frame(id).to_vec();
        self.pinned_frames.extend_from_slice(&frame);
        self.features.pin(id as usize);
        self.aux.pin(id as usize);
        (self.frame_slots + k) as FrameId
    }

    /// Adds a transition at the current maximum priority, replacing the oldest unpinned one
    /// when full.
    pub fn push(&mut self, t: Transition) -> usize {
        self.insert(t, false)
    }

    /// Adds an operator's (expert) transition that is never overwritten.
    pub fn push_pinned(&mut self, mut t: Transition) -> usize {
        t.state = self.copy_to_pinned(t.state);
        t.next = t.next.map(|n| self.copy_to_pinned(n));
        self.insert(t, true)
    }

    fn insert(&mut self, t: Transition, pin: bool) -> usize {
        let cap = self.cfg.capacity;
        let slot = if self.transitions.len() < cap {
            self.transitions.push(t);
            self.len += 1;
            self.transitions.len() - 1
        } else {
            assert!(
                self.pinned < cap,
                "the replay is full of pinned transitions"
            );
            // Ring over the unpinned region [pinned, cap).
            let region = cap - self.pinned;
            let s = self.pinned + self.next_slot % region;
            self.next_slot += 1;
            self.transitions[s] = t;
            s
        };
        self.writes += 1;
        self.written[slot] = self.writes;
        let slot = if pin { self.pin(slot) } else { slot };
        self.tree.set(slot, self.max_priority);
        slot
    }

    /// Moves a just-written transition into the pinned prefix of the slots.
    fn pin(&mut self, slot: usize) -> usize {
        let target = self.pinned;
        self.transitions.swap(target, slot);
        self.written.swap(target, slot);
        let p = self.tree.get(target);
        self.tree.set(
            slot,
            if slot < self.transitions.len() && slot != target {
                p
            } else {
                0.0
            },
        );
        self.pinned += 1;
        target
    }

    /// A fingerprint of what is stored: every transition in slot order with its frames'
    /// bytes, action, reward, end and pinning (not the priorities, which training moves).
    /// Two replays filled by the same pushes have the same digest.
    pub fn digest(&self) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let mut eat = |bytes: &[u8]| {
            for &b in bytes {
                h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
            }
        };
        for (slot, t) in self.transitions.iter().enumerate() {
            eat(&[(slot < self.pinned) as u8]);
            eat(self.frame(t.state));
            eat(&t.action.to_le_bytes());
            eat(&t.reward.to_bits().to_le_bytes());
            match t.next {
                Some(n) => eat(self.frame(n)),
                None => eat(b"end"),
            }
        }
        h
    }

    pub fn transition(&self, slot: usize) -> Transition {
        self.transitions[slot]
    }

    pub fn priority(&self, slot: usize) -> f64 {
        self.tree.get(slot)
    }

    /// Sets priorities from |TD| errors: p = (|td| + eps)^alpha, skipping slots rewritten since
    /// they were sampled (their stamp moved on).
    pub fn update_priorities(&mut self, slots: &[usize], stamps: &[u64], td_abs: &[f32]) {
        for ((&s, &stamp), &td) in slots.iter().zip(stamps).zip(td_abs) {
            if self.written.get(s) != Some(&stamp) {
                continue;
            }
            let p = ((td.abs() + self.cfg.eps) as f64).powf(self.cfg.alpha as f64);
            self.max_priority = self.max_priority.max(p);
            self.tree.set(s, p);
        }
    }

    /// Stratified proportional sampling of `n` transitions with importance weights
    /// w = (N P(i))^-beta / max_j w_j, the maximum taken over the whole buffer (min priority).
    pub fn sample(&self, n: usize, beta: f32, rng: &mut impl Rng, out: &mut Batch) {
        assert!(self.len > 0, "sampling from an empty replay");
        let total = self.tree.total();
        let seg = total / n as f64;
        let p_min = self.tree.min() / total;
        let len = self.len as f64;
        let max_w = (len * p_min).powf(-beta as f64);
        let (fb, d, ad) = (self.cfg.frame_bytes, self.cfg.feature_dim, self.cfg.aux_dim);
        out.slots.clear();
        out.stamps.clear();
        out.weights.clear();
        out.actions.clear();
        out.rewards.clear();
        out.not_done.clear();
        // A replay that keeps cached features hands those out, not the frames they came
        // from: the learner of a frozen trunk never reads the frames, and copying 2 x 32
        // frames out of a buffer too large for any cache cost the acting thread cache misses
        // on every lastK step for data nothing read.
        let frames = d == 0;
        let fb = if frames { fb } else { 0 };
        out.states.resize(n * fb, 0);
        out.next_states.resize(n * fb, 0);
        out.features.resize(n * d, 0.0);
        out.next_features.resize(n * d, 0.0);
        out.aux.resize(n * ad, 0.0);
        for k in 0..n {
            let u = (seg * k as f64 + rng.random::<f64>() * seg).min(total * (1.0 - 1e-12));
            let slot = self.tree.find(u).min(self.len - 1);
            let t = self.transitions[slot];
            let p = self.tree.get(slot) / total;
            out.slots.push(slot);
            out.stamps.push(self.written[slot]);
            out.weights
                .push(((len * p).powf(-beta as f64) / max_w) as f32);
            out.actions.push(t.action);
            out.rewards.push(t.reward);
            out.not_done.push(if t.next.is_some() { 1.0 } else { 0.0 });
            if frames {
                out.states[k * fb..(k + 1) * fb].copy_from_slice(self.frame(t.state));
            } else {
                out.features[k * d..(k + 1) * d].copy_from_slice(self.features(t.state));
            }
            if ad > 0 {
                out.aux[k * ad..(k + 1) * ad].copy_from_slice(self.aux(t.state));
            }
            match t.next {
                Some(nx) if frames => {
                    out.next_states[k * fb..(k + 1) * fb].copy_from_slice(self.frame(nx))
                }
                Some(nx) => {
                    out.next_features[k * d..(k + 1) * d].copy_from_slice(self.features(nx))
                }
                None => {
                    out.next_states[k * fb..(k + 1) * fb].fill(0);
                    out.next_features[k * d..(k + 1) * d].fill(0.0);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn replay(capacity: usize) -> Replay {
        replay_keeping(capacity, 1)
    }

    /// A replay of 2-byte frames that keeps `feature_dim` (0 or 1) cached features per frame.
    fn replay_keeping(capacity: usize, feature_dim: usize) -> Replay {
        Replay::new(ReplayConfig {
            capacity,
            frame_bytes: 2,
            feature_dim,
            aux_dim: 2,
            streams: 1,
            alpha: 0.6,
            eps: 0.01,
        })
    }

    fn fill(r: &mut Replay, n: usize) {
        let keeps = r.cfg.feature_dim > 0;
        let mut prev = r.add_frame(
            &[0, 0],
            keeps.then_some([0.0f32].as_slice()),
            Some(&[0.0, 0.0]),
        );
        for i in 0..n {
            let x = (i + 1) as f32;
            let next = r.add_frame(
                &[(i + 1) as u8, 7],
                keeps.then_some(std::slice::from_ref(&x)),
                Some(&[x, -x]),
            );
            r.push(Transition {
                state: prev,
                action: i as u16,
                reward: i as f32,
                next: Some(next),
            });
            prev = next;
        }
    }

    #[test]
    fn importance_weights_match_a_hand_computation() {
        let mut r = replay(4);
        fill(&mut r, 4);
        // |td| chosen so that priorities are (td + 0.01)^0.6 = 1, 2^0.6, 3^0.6, 4^0.6.
        let td: Vec<f32> = [1.0f64, 2.0, 3.0, 4.0]
            .iter()
            .map(|p| (p - 0.01) as f32)
            .collect();
        let stamps = r.written.clone();
        r.update_priorities(&[0, 1, 2, 3], &stamps, &td);
        let ps: Vec<f64> = (1..=4).map(|p| (p as f64).powf(0.6)).collect();
        let total: f64 = ps.iter().sum();
        let mut b = Batch::default();
        r.sample(4, 0.5, &mut rand::rngs::StdRng::seed_from_u64(3), &mut b);
        // Stratified: one sample per quarter of the total mass.
        for (k, &slot) in b.slots.iter().enumerate() {
            let w_hand = ((4.0 * ps[slot] / total).powf(-0.5)) / ((4.0 * ps[0] / total).powf(-0.5));
            assert!(
                (b.weights[k] as f64 - w_hand).abs() < 1e-5,
                "slot {slot}: {} vs {w_hand}",
                b.weights[k]
            );
            assert_eq!(b.actions[k] as usize, slot);
        }
        let mut sorted = b.slots.clone();
        sorted.sort();
        assert_eq!(sorted, vec![0, 1, 2, 3]);
    }

    #[test]
    fn transitions_refer_to_their_own_frames_and_features_after_wrapping() {
        for feature_dim in [0, 1] {
            let mut r = replay_keeping(8, feature_dim);
            fill(&mut r, 30);
            let mut b = Batch::default();
            r.sample(8, 1.0, &mut rand::rngs::StdRng::seed_from_u64(1), &mut b);
            for k in 0..8 {
                let a = b.actions[k] as usize;
                assert!(a >= 22, "old transitions were replaced");
                if feature_dim == 0 {
                    assert_eq!(b.states[2 * k], a as u8, "state frame of transition {a}");
                    assert_eq!(b.next_states[2 * k], (a + 1) as u8);
                } else {
                    assert_eq!(b.features[k], a as f32, "features of transition {a}");
                    assert_eq!(b.next_features[k], (a + 1) as f32);
                }
                assert_eq!(
                    &b.aux[2 * k..2 * k + 2],
                    &[a as f32, -(a as f32)],
                    "depth target"
                );
            }
            // Where features are kept, the frames they came from stay out of the batch.
            assert_eq!(b.states.is_empty(), feature_dim > 0);
            assert_eq!(b.next_states.is_empty(), feature_dim > 0);
        }
    }

    #[test]
    fn new_transitions_enter_at_max_priority_and_pinned_ones_survive() {
        let mut r = replay(4);
        fill(&mut r, 2);
        let stamp = r.written[0];
        r.update_priorities(&[0], &[stamp], &[5.0]);
        let f = r.add_frame(&[9, 9], Some(&[9.0]), Some(&[9.0, 8.0]));
        let s = r.push_pinned(Transition {
            state: f,
            action: 99,
            reward: 1.0,
            next: None,
        });
        assert_eq!(s, 0, "pinned transitions live in the prefix");
        assert!((r.priority(s) - (5.01f64).powf(0.6)).abs() < 1e-6);
        fill(&mut r, 20);
        assert_eq!(
            r.transition(0).action,
            99,
            "an expert transition is never overwritten"
        );
        assert_eq!(r.frame(r.transition(0).state), &[9, 9], "nor is its frame");
        assert_eq!(
            r.aux(r.transition(0).state),
            &[9.0, 8.0],
            "nor its depth target"
        );
        assert_eq!(r.len(), 4);
    }

    #[test]
    fn a_slot_rewritten_since_sampling_keeps_its_new_priority() {
        let mut r = replay(4);
        fill(&mut r, 4);
        let old = r.written[0];
        fill(&mut r, 1); // the ring wraps: slot 0 holds a new transition
        let fresh = r.tree.get(0);
        r.update_priorities(&[0], &[old], &[100.0]);
        assert_eq!(r.tree.get(0), fresh, "the stale update is skipped");
        let now = r.written[0];
        r.update_priorities(&[0], &[now], &[100.0]);
        assert!(r.tree.get(0) > fresh);
    }
}
