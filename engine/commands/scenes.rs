//! `pedrisk scenes`: the built-in scenes with their intent, or
//! (`--generate N`) a seeded corpus of generated scene files.

use std::path::PathBuf;

use clap::Args;
use pedrisk_scenes::generate::{self, Split};
use pedrisk_scenes::{Scene, catalogue};

use crate::error::EngineError;

/// Largest corpus one call writes.
pub const MAX_GENERATED: usize = 100_000;

#[derive(Args, Debug, Default)]
pub struct ScenesArgs {
    /// Draw N scenes from the catalogue's intents (approach angles, speeds 0.5–2.5 m/s, offsets, stops, turns, crowds, static hazards) and write them as scene TOML (needs --out).
    #[arg(long, value_name = "N", requires = "out")]
    pub generate: Option<usize>,
    #[command(flatten)]
    pub random: pedrisk_lab::batch::Seed,
    /// Directory for the generated scenes: <out>/{train,validation,test}/gen_<seed>_<k>.toml.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Runs `scenes` and returns what it prints.
pub fn scenes(args: &ScenesArgs) -> Result<String, EngineError> {
    if let Some(n) = args.generate {
        return generate_corpus(n, args);
    }
    let mut list = String::new();
    for (name, text) in catalogue::BUILTIN {
        let scene = Scene::parse(name, text)?;
        list.push_str(&format!("{name:16} {}\n", scene.intent));
    }
    Ok(list)
}

fn generate_corpus(n: usize, args: &ScenesArgs) -> Result<String, EngineError> {
    if n == 0 || n > MAX_GENERATED {
        return Err(EngineError::Usage(format!("--generate must be 1 to {MAX_GENERATED}, got {n}")));
    }
    let out = args.out.as_ref().ok_or_else(|| EngineError::Usage("--generate needs --out DIR".into()))?;
    let mut counts = [0usize; 3];
    for k in 0..n {
        let scene = generate::generate_one(k, args.random.seed);
        // A scene that fails its own checks is a bug of the generator, not of the user's input.
        generate::check(&scene)?;
        let (dir, slot) = match generate::split_of(k) {
            Split::Train => ("train", 0),
            Split::Validation => ("validation", 1),
            Split::Test => ("test", 2),
        };
        counts[slot] += 1;
        let path = out.join(dir).join(format!("{}.toml", scene.name));
        pedrisk_lab::optimize::write_atomic(&path, scene.toml.as_bytes())?;
    }
    Ok(format!(
        "{n} scenes (seed {}) in {}: train {}, validation {}, test {}\n",
        args.random.seed,
        out.display(),
        counts[0],
        counts[1],
        counts[2]
    ))
}
