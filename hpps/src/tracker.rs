//! Tracking several idle trolleys in the world frame: association between frames,
//! track creation and loss, and the choice of the target trolley.
//!
//! Each detection (a trolley pose in the robot frame, e.g. from
//! [`crate::geometry::locate`]) is moved to the world frame with odometry. Detections
//! are matched to tracks greedily by increasing distance within a gate; with a gate
//! below half the smallest spacing between idle trolleys this greedy matching is the
//! optimal assignment. Each track runs its own MMAF ([`crate::filter::Mmaf`]). A track
//! is *confirmed* after `min_hits` matches and dropped after `max_misses` consecutive
//! frames in which it should have been seen but was not (frames where it is out of
//! view do not count). The target is kept while it lives; when it is lost the nearest
//! confirmed track to the robot becomes the target. In the tracker's first frames a
//! track matched in every one of them is eligible too (SORT's start-up rule): there is
//! no history yet to confirm against, and waiting for `min_hits` left the first frames
//! of every approach without a pose. Such a start-up target that is missed while another
//! track has been matched in every frame since it appeared passes to that one: its first
//! view was wrong. Two tracks within one gate of each other are one trolley
//! seen twice: when one of them is missed while the other is matched, the missed one is dropped
//! and the target, if it was that one, passes to the other.
use crate::filter::{rotate_covariance, Cov3, Mmaf, MmafParams, RangeGate};
use crate::pose::Pose2;
use serde::{Deserialize, Serialize};

/// Tracker settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackerParams {
    /// Association gate: maximum centre distance between a track and a detection, m.
    pub gate: f64,
    /// Matches needed before a track is confirmed (eligible as target).
    pub min_hits: usize,
    /// Consecutive in-view misses after which a track is dropped.
    pub max_misses: usize,
    /// Per-track filter.
    pub mmaf: MmafParams,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            gate: 0.6,
            min_hits: 3,
            max_misses: 8,
            mmaf: MmafParams::default(),
        }
    }
}

/// One tracked trolley.
#[derive(Clone, Debug)]
pub struct Track {
    /// Track number, unique for the tracker's lifetime (from 1).
    pub id: u32,
    /// Filtered pose, world frame.
    pub pose: Pose2,
    /// Number of matched detections.
    pub hits: usize,
    /// Consecutive in-view frames without a match.
    pub misses: usize,
    /// Covariance of `pose` (world frame), when the detections came with theirs
    /// ([`Tracker::update_with_covariance`]) or the filter has two inliers to estimate it from.
    pub covariance: Option<Cov3>,
    filter: Mmaf,
    gate: RangeGate,
    /// The tracker's frame count when the track was created.
    born: usize,
}

impl Track {
    /// Whether the track has enough hits to be a target.
    pub fn confirmed(&self, p: &TrackerParams) -> bool {
        self.hits >= p.min_hits
    }

    /// Whether the track was matched in every frame since it was created (`frames`: the
    /// tracker's frame count now).
    fn never_missed(&self, frames: usize) -> bool {
        self.hits == frames + 1 - self.born
    }
}

/// The multi-trolley tracker.
#[derive(Clone, Debug)]
pub struct Tracker {
    params: TrackerParams,
    tracks: Vec<Track>,
    next_id: u32,
    target: Option<u32>,
    /// Updates so far.
    frames: usize,
}

impl Tracker {
    /// A tracker with no tracks.
    pub fn new(params: TrackerParams) -> Self {
        Tracker { params, tracks: vec![], next_id: 1, target: None, frames: 0 }
    }

    /// The settings.
    pub fn params(&self) -> TrackerParams {
        self.params
    }

    /// The live tracks.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// Updates with one frame's detections (robot frame) taken at odometry pose
    /// `robot_world`; every track counts as in view.
    pub fn update(&mut self, robot_world: Pose2, detections: &[Pose2]) {
        self.update_with_visibility(robot_world, detections, |_| true)
    }

    /// As [`Tracker::update`], with `in_view(world_pose)` telling whether a track
    /// could have been seen this frame (e.g. inside the camera's field of view);
    /// unseen tracks are neither matched nor charged a miss.
    pub fn update_with_visibility(
        &mut self,
        robot_world: Pose2,
        detections: &[Pose2],
        in_view: impl Fn(&Pose2) -> bool,
    ) {
        self.update_inner(robot_world, detections, None, in_view)
    }

    /// As [`Tracker::update_with_visibility`], with each detection's (x, y, θ) covariance in the
    /// robot frame; each track's filter then propagates them into [`Track::covariance`].
    pub fn update_with_covariance(
        &mut self,
        robot_world: Pose2,
        detections: &[(Pose2, Cov3)],
        in_view: impl Fn(&Pose2) -> bool,
    ) {
        let poses: Vec<Pose2> = detections.iter().map(|d| d.0).collect();
        let covs: Vec<Cov3> = detections.iter().map(|d| rotate_covariance(&d.1, robot_world.theta)).collect();
        self.update_inner(robot_world, &poses, Some(&covs), in_view)
    }

    fn update_inner(
        &mut self,
        robot_world: Pose2,
        detections: &[Pose2],
        covs: Option<&[Cov3]>,
        in_view: impl Fn(&Pose2) -> bool,
    ) {
        self.frames += 1;
        let range = |d: &Pose2| d.x.hypot(d.y);
        let push = |f: &mut Mmaf, di: usize, d: Pose2| f.push_view(d, range(&detections[di]), covs.map(|c| c[di]));
        let dets: Vec<Pose2> = detections.iter().map(|d| robot_world.compose(d)).collect();
        let mut pairs: Vec<(f64, usize, usize)> = vec![];
        for (ti, t) in self.tracks.iter().enumerate() {
            for (di, d) in dets.iter().enumerate() {
                let dist = t.pose.distance(d);
                if dist <= self.params.gate {
                    pairs.push((dist, ti, di));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut track_used = vec![false; self.tracks.len()];
        let mut det_used = vec![false; dets.len()];
        for (_, ti, di) in pairs {
            if track_used[ti] || det_used[di] {
                continue;
            }
            track_used[ti] = true;
            det_used[di] = true;
            let t = &mut self.tracks[ti];
            // A close view after a far one is a hit, not an observation (see `MmafParams::min_range`).
            if t.gate.admit(&self.params.mmaf, range(&detections[di]).min(robot_world.distance(&t.pose))) {
                t.pose = push(&mut t.filter, di, dets[di]);
                t.covariance = t.filter.covariance();
            }
            t.hits += 1;
            t.misses = 0;
        }
        for (ti, t) in self.tracks.iter_mut().enumerate() {
            if !track_used[ti] && in_view(&t.pose) {
                t.misses += 1;
            }
        }
        // Two tracks within one gate of each other are one trolley seen twice (a duplicate box,
        // a wrong first view that the right ones no longer reach): the one missed this frame is
        // dropped and, if it was the target, the target passes to the one matched.
        let matched: Vec<&Track> = (self.tracks.iter().zip(&track_used)).filter(|(_, &u)| u).map(|(t, _)| t).collect();
        let mut absorbed: Vec<(u32, u32)> = vec![];
        for (t, _) in self.tracks.iter().zip(&track_used).filter(|(_, &u)| !u) {
            let gap = |m: &&Track| m.pose.distance(&t.pose);
            let beside = matched.iter().filter(|m| gap(m) <= self.params.gate).min_by(|a, b| gap(a).total_cmp(&gap(b)));
            if let Some(m) = beside {
                absorbed.push((t.id, m.id));
            }
        }
        if let Some(&(_, into)) = absorbed.iter().find(|a| Some(a.0) == self.target) {
            self.target = Some(into);
        }
        let (p, target) = (self.params, self.target);
        self.tracks.retain(|t| {
            let tentative_dead = !t.confirmed(&p) && t.misses > 1;
            let dead = t.misses > p.max_misses || tentative_dead || absorbed.iter().any(|a| a.0 == t.id);
            !dead || (Some(t.id) == target && t.misses <= p.max_misses)
        });
        for (di, d) in dets.iter().enumerate() {
            if !det_used[di] {
                let mut filter = Mmaf::new(self.params.mmaf);
                let pose = push(&mut filter, di, *d);
                let mut gate = RangeGate::default();
                gate.admit(&self.params.mmaf, range(&detections[di]));
                let covariance = filter.covariance();
                self.tracks.push(Track {
                    id: self.next_id,
                    pose,
                    hits: 1,
                    misses: 0,
                    covariance,
                    filter,
                    gate,
                    born: self.frames,
                });
                self.next_id += 1;
            }
        }
        if self.target.is_some_and(|id| !self.tracks.iter().any(|t| t.id == id)) {
            self.target = None;
        }
        // A start-up target (unconfirmed) that is missed while another track is matched in
        // every frame since it appeared was a wrong first view: the target passes on. In
        // eval-pipeline seed 108 the first view, flipped and 0.65 m off, held the target for
        // three frames while the right views fed a second track beside it.
        let (frames, p) = (self.frames, self.params);
        if let Some(t) = self.target().filter(|t| !t.confirmed(&p) && t.misses > 0) {
            let (id, pose) = (t.id, t.pose);
            let next = self
                .tracks
                .iter()
                .filter(|t| t.id != id && t.never_missed(frames))
                .min_by(|a, b| a.pose.distance(&pose).total_cmp(&b.pose.distance(&pose)));
            if let Some(n) = next {
                self.target = Some(n.id);
            }
        }
        if self.target.is_none() {
            let frames = self.frames;
            self.target = self
                .tracks
                .iter()
                .filter(|t| t.confirmed(&self.params) || t.hits == frames)
                .min_by(|a, b| {
                    let da = a.pose.distance(&robot_world);
                    let db = b.pose.distance(&robot_world);
                    da.total_cmp(&db)
                })
                .map(|t| t.id);
        }
    }

    /// The current target track.
    pub fn target(&self) -> Option<&Track> {
        self.target.and_then(|id| self.tracks.iter().find(|t| t.id == id))
    }

    /// The target's filtered pose in the frame of a robot at `robot_world`.
    pub fn target_in_robot_frame(&self, robot_world: Pose2) -> Option<Pose2> {
        self.target().map(|t| robot_world.between(&t.pose))
    }

    /// Drops the current target (e.g. after it was collected); the next update
    /// picks the nearest remaining confirmed track.
    pub fn release_target(&mut self) {
        if let Some(id) = self.target.take() {
            self.tracks.retain(|t| t.id != id);
        }
    }
}
