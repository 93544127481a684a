//! `strata study`: run a study file into a folder, merge shard folders, rewrite a report.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use crate::progress_bar::StudyProgress;
use strata::study::{self, Shard, Study, StudyOptions};

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct StudyArgs {
    #[command(subcommand)]
    action: Option<StudyAction>,
    /// Study file (TOML; see studies/ci.toml).
    #[arg(required = true)]
    study: Option<PathBuf>,
    /// Result folder: new or empty, or this study's folder with --resume.
    #[arg(short, long, required = true)]
    output: Option<PathBuf>,
    /// Continue a folder that holds part of this study (after a kill, or a stop).
    #[arg(long)]
    resume: bool,
    /// Run shard K of N (1-based), balanced by expected cost; join the folders with
    /// `strata study merge`.
    #[arg(long)]
    shard: Option<String>,
    #[command(flatten)]
    device: crate::DeviceArgs,
    /// Stop after N new runs (exit status 3; --resume continues).
    #[arg(long)]
    stop_after_runs: Option<usize>,
}

#[derive(clap::Subcommand)]
enum StudyAction {
    /// Join the folders of a study's shards into one and write its report (exit status 3
    /// when runs are still missing).
    Merge {
        /// Shard folders.
        #[arg(required = true)]
        folders: Vec<PathBuf>,
        /// The merged folder (new or empty).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Write report.html and report.md of a finished (or merged) study folder again.
    Report { folder: PathBuf },
}

/// What `run` did, for the exit status.
pub enum Finished {
    Complete,
    Stopped,
}

pub fn run(args: StudyArgs) -> Result<Finished> {
    match args.action {
        Some(StudyAction::Merge { folders, output }) => {
            let (rows, missing) = study::merge(&folders, &output)?;
            if missing > 0 {
                eprintln!(
                    "merged {rows} runs into {}; {missing} runs are still missing (run or resume their shards, then merge again into a new folder) — no report written",
                    output.display()
                );
                return Ok(Finished::Stopped);
            } else {
                eprintln!(
                    "merged {rows} runs into {}; report: {}",
                    output.display(),
                    output.join(study::report::HTML).display()
                );
            }
            Ok(Finished::Complete)
        }
        Some(StudyAction::Report { folder }) => {
            study::report_folder(&folder)?;
            eprintln!("report: {}", folder.join(study::report::HTML).display());
            Ok(Finished::Complete)
        }
        None => run_study(args),
    }
}

fn run_study(args: StudyArgs) -> Result<Finished> {
    let (Some(file), Some(output)) = (args.study, args.output) else {
        bail!("strata study needs a study file and -o FOLDER");
    };
    let study = Study::load(&file)?;
    let shard: Option<Shard> = args
        .shard
        .as_deref()
        .map(str::parse)
        .transpose()
        .context("--shard")?;
    let mut renderer = args.device.renderer()?;
    let options = StudyOptions {
        shard,
        resume: args.resume,
        stop_after_runs: args.stop_after_runs,
    };
    let progress = StudyProgress::new();
    let outcome = match study::run_study(&study, &output, &mut renderer, &options, &progress) {
        Err(strata::Error::StudyStarted { dir }) => bail!(
            "{} already holds this study's results; pass --resume to continue it, or choose another folder",
            dir.display()
        ),
        outcome => outcome.with_context(|| format!("study {}", file.display()))?,
    };
    let stages: Vec<String> = outcome
        .stage_seconds
        .iter()
        .map(|(stage, s)| format!("{stage} {s:.1} s"))
        .collect();
    eprintln!(
        "{}: {} of {} runs done ({} now){}; {}",
        study.name,
        outcome.done_before + outcome.done_now,
        outcome.runs,
        outcome.done_now,
        shard.map_or(String::new(), |s| format!(" in shard {s}")),
        if stages.is_empty() {
            "nothing to do".into()
        } else {
            stages.join(", ")
        }
    );
    if !outcome.complete {
        eprintln!(
            "stopped; run the same command with --resume to continue into {}",
            output.display()
        );
        return Ok(Finished::Stopped);
    }
    if shard.is_some() {
        eprintln!("shard done; join the shard folders with `strata study merge FOLDER… -o MERGED`");
    } else {
        eprintln!("report: {}", output.join(study::report::HTML).display());
    }
    Ok(Finished::Complete)
}
