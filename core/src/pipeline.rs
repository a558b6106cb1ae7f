//! One assembly path: the stages, their parameters and the executor, from
//! one [`PipelineSettings`] value.
//!
//! Every caller (the CLI's commands through `Config::pipeline`, the host
//! API, benches and tests) adds [`PipelinePlugin`] and then its own source
//! and sinks, so that a parameter inserted here is inserted everywhere, and
//! the variant label of stabilised warnings cannot differ between commands.

use bevy_app::{App, Plugin, Update};
use bevy_ecs::schedule::{MultiThreadedExecutor, SingleThreadedExecutor};
use pedrisk_components::perception::Segmentation;
use pedrisk_components::{
    CueProfile, DistanceParams, FilteredVariant, HysteresisParams, Method, MetricParams, RiskParams, TtcParams, Variant,
};
use pedrisk_systems::CorePlugin;
use pedrisk_systems::perception::stage::{PerceptionParams, PerceptionPlugin};
use pedrisk_systems::warn::CueMethod;

/// Which bevy executor runs the per-frame schedule, and how many threads
/// the compute pool has for the multi-threaded one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Parallelism {
    /// Every system on the calling thread: lowest overhead, deterministic
    /// order, the default for firmware.
    #[default]
    Single,
    /// bevy's multi-threaded executor over a compute pool of this many
    /// threads (0: one per core). The pool is process-wide: the first
    /// engine to start fixes its size.
    Multi {
        /// Compute pool threads.
        threads: usize,
    },
}

/// The perception stages' settings: how objects are segmented, and the
/// `[perception]` parameters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PerceptionSettings {
    /// Masks (experiments 2, 4) or clusters (3, 5 and real cameras).
    pub segmentation: Segmentation,
    /// Fuse, Segment, Cluster, Track and Stabilise parameters.
    pub params: PerceptionParams,
}

/// Every parameter of the pipeline, validated by the caller (the CLI's
/// `Config` validates `pedrisk.toml`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PipelineSettings {
    /// `[distance]`: the distance baseline.
    pub distance: DistanceParams,
    /// `[ttc]`: the time-to-contact baseline.
    pub ttc: TtcParams,
    /// `[risk]`: the probabilistic risk model.
    pub risk: RiskParams,
    /// `[hysteresis]`: N_on / N_off per method.
    pub hysteresis: HysteresisParams,
    /// `[metrics]`: the ideal warning.
    pub metrics: MetricParams,
    /// `[warn] cue_method`: whose warnings pick the most relevant object.
    pub cue_method: Method,
    /// `[cue]`: the audio cue profile.
    pub cue: CueProfile,
    /// The perception stages, for depth sources; `None` when the source
    /// gives object states itself (experiment 1, recorded states).
    pub perception: Option<PerceptionSettings>,
    /// The executor.
    pub parallelism: Parallelism,
}

impl Default for PipelineSettings {
    /// Every default, with perception on clusters (what a device runs).
    fn default() -> Self {
        Self {
            distance: DistanceParams::default(),
            ttc: TtcParams::default(),
            risk: RiskParams::default(),
            hysteresis: HysteresisParams::default(),
            metrics: MetricParams::default(),
            cue_method: CueMethod::default().0,
            cue: CueProfile::default(),
            perception: Some(PerceptionSettings::default()),
            parallelism: Parallelism::Single,
        }
    }
}

impl PipelineSettings {
    /// The same settings with the given perception (or none).
    pub fn with_perception(mut self, perception: Option<PerceptionSettings>) -> Self {
        self.perception = perception;
        self
    }
}

/// The core stages with every parameter of [`PipelineSettings`] as a
/// resource, the perception stages when configured, and the executor.
/// Sources and sinks are added beside it.
pub struct PipelinePlugin(pub PipelineSettings);

impl Plugin for PipelinePlugin {
    fn build(&self, app: &mut App) {
        let s = &self.0;
        app.add_plugins(CorePlugin);
        app.insert_resource(s.distance)
            .insert_resource(s.ttc)
            .insert_resource(s.risk)
            .insert_resource(s.hysteresis)
            .insert_resource(s.metrics)
            .insert_resource(CueMethod(s.cue_method))
            .insert_resource(s.cue);
        if let Some(p) = &s.perception {
            app.insert_resource(p.segmentation).insert_resource(p.params);
            // Hysteresis on stabilised tracks is the table's third block (Hyst+JPDAF).
            if p.params.stabilise {
                app.insert_resource(FilteredVariant(Variant::Jpdaf));
            }
            app.add_plugins(PerceptionPlugin);
        }
        set_parallelism(app, s.parallelism);
    }
}

/// Sets the executor of the per-frame schedule (and the process-wide
/// compute pool for the multi-threaded one).
pub fn set_parallelism(app: &mut App, parallelism: Parallelism) {
    match parallelism {
        Parallelism::Single => {
            app.edit_schedule(Update, |s| {
                s.set_executor(SingleThreadedExecutor::new());
            });
        }
        Parallelism::Multi { threads } => {
            bevy_tasks::ComputeTaskPool::get_or_init(|| {
                let b = bevy_tasks::TaskPoolBuilder::new();
                if threads > 0 { b.num_threads(threads).build() } else { b.build() }
            });
            app.edit_schedule(Update, |s| {
                s.set_executor(MultiThreadedExecutor::new());
            });
        }
    }
    // The outer schedule only runs Update: no threads for it.
    app.edit_schedule(bevy_app::Main, |s| {
        s.set_executor(SingleThreadedExecutor::new());
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use pedrisk_components::FilteredVariant;

    #[test]
    fn stabilised_perception_labels_its_warnings_jpdaf() {
        let mut stabilised = PerceptionSettings::default();
        stabilised.params.stabilise = true;
        let variant = |perception| {
            let mut app = App::new();
            app.add_plugins(PipelinePlugin(PipelineSettings::default().with_perception(perception)));
            app.world().resource::<FilteredVariant>().0
        };
        assert_eq!(variant(Some(stabilised)), Variant::Jpdaf);
        assert_eq!(variant(Some(PerceptionSettings::default())), Variant::Hysteresis);
        assert_eq!(variant(None), Variant::Hysteresis);
    }
}
