//! The Warn stage's selection of the most relevant object: of the tracks
//! whose filtered warning is on for the cue method, the one with the
//! highest score (highest risk; for the distance and TTC methods, the
//! smallest distance or time, as those scores fall as danger grows).

use bevy_ecs::prelude::*;
use pedrisk_components::{Method, MostRelevant, ObjectState, TrackId, Warning};

use crate::assess::TrackAssessments;

/// Which method's warnings drive the cues.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct CueMethod(pub Method);

impl Default for CueMethod {
    fn default() -> Self {
        Self(Method::Risk)
    }
}

/// The Warn stage's choice of the most relevant warned object (by `[warn] cue_method`).
pub fn select_most_relevant(
    cue: Res<CueMethod>,
    mut out: ResMut<MostRelevant>,
    tracks: Query<(Entity, &TrackId, &ObjectState, &Warning, TrackAssessments)>,
) {
    let m = cue.0;
    let mut best: Option<(f64, Entity, u32, ObjectState, f64)> = None;
    for (e, id, st, w, a) in &tracks {
        if !w.filtered(m) {
            continue;
        }
        let value = a.get(m).value;
        // Higher is more relevant; ties go to the lower id for determinism.
        let key = if m == Method::Risk { value } else { -value };
        let better = match &best {
            None => true,
            Some((k, _, bid, _, _)) => key > *k || (key == *k && id.0 < *bid),
        };
        if better {
            best = Some((key, e, id.0, *st, value));
        }
    }
    *out = match best {
        None => MostRelevant::default(),
        Some((_, e, id, st, value)) => MostRelevant {
            track: Some((e, id)),
            method: Some(m),
            azimuth_rad: st.p.y.atan2(st.p.x),
            distance_m: st.p.length(),
            value,
        },
    };
}
