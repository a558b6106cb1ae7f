//! The files every run writes with `--out DIR` (ARCHITECTURE.md, "Files a
//! run writes"): `truth.csv`, `states.csv` and `warnings.csv`, streamed
//! frame by frame so memory stays bounded. `report.json` is written by the
//! engine at the end of the run, as it needs the totals.
//!
//! Numbers are printed in Rust's shortest round-trip form, so a reader gets
//! back exactly the value the engine used.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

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

/// Open writers of one run's CSV files. The first write error is kept and
/// writing stops; the host reports it once at the end of the run.
#[derive(Resource)]
pub struct RunFiles {
    pub dir: PathBuf,
    truth: BufWriter<File>,
    states: BufWriter<File>,
    warnings: BufWriter<File>,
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
        let open = |name: &str, header: &str| -> Result<BufWriter<File>, String> {
            let path = dir.join(name);
            let mut w = BufWriter::new(File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?);
            writeln!(w, "{header}").map_err(|e| format!("{}: {e}", path.display()))?;
            Ok(w)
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

    /// Flushes the files; returns the first error of the run, if any.
    pub fn finish(&mut self) -> Result<(), crate::OutputError> {
        for (name, w) in
            [("truth.csv", &mut self.truth), ("states.csv", &mut self.states), ("warnings.csv", &mut self.warnings)]
        {
            if let Err(e) = w.flush()
                && self.error.is_none()
            {
                self.error = Some(format!("{}: {e}", self.dir.join(name).display()));
            }
        }
        self.error.take().map_or(Ok(()), |e| Err(crate::OutputError(e)))
    }

    fn write_frame(&mut self, t: f64, truth: &GroundTruthFrame, variant: Variant) -> std::io::Result<()> {
        if truth.available {
            for o in &truth.objects {
                writeln!(self.truth, "{t},{},{},{}", o.id, o.p.x, o.p.y)?;
            }
        }
        self.rows.sort_by_key(|r| r.id);
        for r in &self.rows {
            let s = r.state;
            writeln!(self.states, "{t},{},{},{},{},{}", r.id, s.p.x, s.p.y, s.v.x, s.v.y)?;
            for m in Method::ALL {
                let i = m.index();
                for (v, warn) in [(Variant::Plain, r.warning.raw[i]), (variant, r.warning.hysteresis[i].on)] {
                    writeln!(
                        self.warnings,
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
