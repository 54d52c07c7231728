//! `deixis`: which window is the person pointing at?

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use std::process::ExitCode;

mod cmd_ate;
mod cmd_calibrate;
mod cmd_detect;
mod cmd_draw;
mod cmd_eval;
mod cmd_import;
mod cmd_perceive;
mod cmd_pose;
mod cmd_render;
mod cmd_select;
mod cmd_simulate;
mod cmd_slam;
mod io;
mod live;
mod plot;
mod report;

/// deixis: a drone sees a person point at a window of a building and says which.
#[derive(Parser)]
#[command(name = "deixis", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Reproduce the seed paper's Tables 2 and 3 in the simulator.
    Simulate(cmd_simulate::Args),
    /// Run live on a video: decide the pointed window, confirm, command the drone.
    Live(live::Args),
    /// Replay an observation log and print decisions as JSON Lines.
    Select(cmd_select::Args),
    /// Build a calibration file from the user's T-pose frames.
    Calibrate(cmd_calibrate::Args),
    /// Score decisions against ground truth with the paper's metrics.
    Eval(cmd_eval::Args),
    /// Import other tools' output into an observation log.
    Import(cmd_import::Args),
    /// Draw one trial of a log: what the drone saw and what was decided.
    Draw(cmd_draw::Args),
    /// Find windows in images or video with a YOLO model (ONNX).
    Detect(cmd_detect::Args),
    /// Find people's BODY_25 skeletons in images or video (BlazePose).
    Pose(cmd_pose::Args),
    /// The image pipeline: people, windows and map points into an observation log.
    Perceive(cmd_perceive::Args),
    /// Track the camera and map the scene (monocular ORB SLAM).
    Slam(cmd_slam::Args),
    /// Render a synthetic flight past a textured facade (frames + ground truth).
    Render(cmd_render::Args),
    /// Absolute trajectory error of a SLAM run (TUM) after Sim(3) alignment.
    Ate(cmd_ate::Args),
}

fn main() -> ExitCode {
    // Negative numbers are values (`--window-s -1` is refused by its range
    // check, not taken for a flag).
    let cmd = Cli::command().mut_subcommands(|s| {
        let s = s.allow_negative_numbers(true);
        s.mut_subcommands(|t| t.allow_negative_numbers(true))
    });
    let cli = match Cli::from_arg_matches(&cmd.get_matches()) {
        Ok(c) => c,
        Err(e) => e.exit(),
    };
    io::on_interrupt_clean_up();
    let r = match cli.command {
        Command::Simulate(a) => cmd_simulate::run(a),
        Command::Live(a) => live::run(a),
        Command::Select(a) => cmd_select::run(a),
        Command::Calibrate(a) => cmd_calibrate::run(a),
        Command::Eval(a) => cmd_eval::run(a),
        Command::Import(a) => cmd_import::run(a),
        Command::Ate(a) => cmd_ate::run(a),
        Command::Slam(a) => cmd_slam::run(a),
        Command::Perceive(a) => cmd_perceive::run(a),
        Command::Render(a) => cmd_render::run(a),
        Command::Pose(a) => cmd_pose::run(a),
        Command::Detect(a) => cmd_detect::run(a),
        Command::Draw(a) => cmd_draw::run(a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        // A reader that went away (`deixis select … | head`) is not an error.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("deixis: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
