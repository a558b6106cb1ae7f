//! The files every run writes with `--out DIR` (ARCHITECTURE.md, "Files a
//! run writes"): `truth.csv`, `states.csv` and `warnings.csv`, streamed
//! frame by frame so memory stays bounded. `report.json` is written by the
//! engine at the end of the run, as it needs the totals.
//!
//! Numbers are printed in Rust's shortest round-trip form, so a reader gets
//! back exactly the value the engine used.

use std::io::Write;
use std::path::{Path, PathBuf};

use pedrisk_output::AtomicFile;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use pedrisk_components::{
    FilteredVariant, FrameClock, GroundTruthFrame, Method, ObjectState, TrackId, Variant, Warning,
};
use pedrisk_systems::PedriskSet;
use pedrisk_systems::assess::TrackAssessments;

pub const TRUTH_HEADER: &str = "t_s,id,px_m,py_m";
pub const STATES_HEADER: &str = "t_s,id,px_m,py_m,vx_mps,vy_mps";
pub const WARNINGS_HEADER: &str = "t_s,id,method,variant,warn,value,px_m,py_m";

/// Open writers of one run's CSV files, each a temporary renamed into place
/// by [`RunFiles::finish`] (an interrupted run leaves none of them half
/// written). The first write error is kept and writing stops; the host
/// reports it once at the end of the run.
#[derive(Resource)]
pub struct RunFiles {
    pub dir: PathBuf,
    truth: Option<AtomicFile>,
    states: Option<AtomicFile>,
    warnings: Option<AtomicFile>,
    pub error: Option<String>,
    rows: Vec<Row>,
}

#[derive(Clone, Copy)]
struct Row {
    id: u32,
    state: ObjectState,
    value: [f64; 3],
    warning: Warning,
}

impl RunFiles {
    pub fn create(dir: &Path) -> Result<RunFiles, crate::OutputError> {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let open = |name: &str, header: &str| -> Result<Option<AtomicFile>, crate::OutputError> {
            let path = dir.join(name);
            let mut w = AtomicFile::create(&path)?;
            writeln!(w, "{header}").map_err(|e| format!("{}: {e}", path.display()))?;
            Ok(Some(w))
        };
        Ok(RunFiles {
            dir: dir.to_path_buf(),
            truth: open("truth.csv", TRUTH_HEADER)?,
            states: open("states.csv", STATES_HEADER)?,
            warnings: open("warnings.csv", WARNINGS_HEADER)?,
            error: None,
            rows: Vec::new(),
        })
    }

    /// Renames the files into place; returns the first error of the run, if
    /// any (then none of them is published).
    pub fn finish(&mut self) -> Result<(), crate::OutputError> {
        let files = [self.truth.take(), self.states.take(), self.warnings.take()];
        if let Some(e) = self.error.take() {
            return Err(crate::OutputError(e));
        }
        for w in files.into_iter().flatten() {
            w.commit()?;
        }
        Ok(())
    }

    fn write_frame(&mut self, t: f64, truth: &GroundTruthFrame, variant: Variant) -> std::io::Result<()> {
        let (Some(truth_csv), Some(states_csv), Some(warnings_csv)) =
            (self.truth.as_mut(), self.states.as_mut(), self.warnings.as_mut())
        else {
            return Err(std::io::Error::other("written after the run finished"));
        };
        if truth.available {
            for o in &truth.objects {
                writeln!(truth_csv, "{t},{},{},{}", o.id, o.p.x, o.p.y)?;
            }
        }
        self.rows.sort_by_key(|r| r.id);
        for r in &self.rows {
            let s = r.state;
            writeln!(states_csv, "{t},{},{},{},{},{}", r.id, s.p.x, s.p.y, s.v.x, s.v.y)?;
            for m in Method::ALL {
                let i = m.index();
                for (v, warn) in [(Variant::Plain, r.warning.raw[i]), (variant, r.warning.hysteresis[i].on)] {
                    writeln!(
                        warnings_csv,
                        "{t},{},{},{},{},{},{},{}",
                        r.id,
                        m.as_str(),
                        v.as_str(),
                        warn as u8,
                        r.value[i],
                        s.p.x,
                        s.p.y
                    )?;
                }
            }
        }
        Ok(())
    }
}

/// Writes the run's CSV files each frame (needs a [`RunFiles`] resource).
pub struct RunFilesPlugin;

impl Plugin for RunFilesPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Update, write_run_files.in_set(PedriskSet::Sink).run_if(resource_exists::<RunFiles>));
    }
}

pub fn write_run_files(
    mut files: ResMut<RunFiles>,
    clock: Res<FrameClock>,
    truth: Res<GroundTruthFrame>,
    variant: Res<FilteredVariant>,
    tracks: Query<(&TrackId, &ObjectState, &Warning, TrackAssessments)>,
) {
    if files.error.is_some() {
        return;
    }
    let files = &mut *files;
    files.rows.clear();
    files.rows.extend(tracks.iter().map(|(id, st, w, a)| {
        let value = Method::ALL.map(|m| a.get(m).value);
        Row { id: id.0, state: *st, value, warning: *w }
    }));
    if let Err(e) = files.write_frame(clock.t_s(), &truth, variant.0) {
        files.error = Some(format!("{}: {e}", files.dir.display()));
    }
}
