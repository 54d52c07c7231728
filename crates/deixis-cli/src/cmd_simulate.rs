//! `deixis simulate`: the paper's experiments in our simulator.

use crate::io::Outputs;
use crate::report::{fmt, metrics_json, table};
use anyhow::{bail, Context, Result};
use deixis_core::engine::SelectOptions;
use deixis_core::log::{decision_to_json, truth_to_json, Decision};
use deixis_core::metrics::{Confusion, Judgement};
use deixis_core::select::Method;
use deixis_sim::experiment::{decide, judge_decisions, table2_columns, table3_columns, Column};
use deixis_sim::protocol::{self, CalibrationMode, Protocol, SimRun};
use std::path::PathBuf;
use std::time::Instant;

/// Reproduce the seed paper's Tables 2 and 3 in the simulator.
#[derive(clap::Args)]
#[command(after_help = "Example:
  deixis simulate                      # both tables, paper vs ours
  deixis simulate --protocol table3 --repeat 3 --json
  deixis simulate --write out/ && deixis select --log out/table2-gazebo.jsonl > d.jsonl")]
pub struct Args {
    /// Which protocol: table2, table3, all (both), or gestures (non-pointing
    /// movements and facings on Table 3's ground: every truth is none).
    #[arg(long, default_value = "all")]
    protocol: String,
    /// Methods to run, comma-separated (paper-2d, paper-3d, fused-ray).
    #[arg(long, default_value = "paper-2d,paper-3d,fused-ray")]
    methods: String,
    /// Seed of every random draw.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Repeat every trial K times (new draws each time).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Print the numbers as JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// Write each protocol's observation logs and truth files into DIR.
    #[arg(long, value_name = "DIR")]
    write: Option<PathBuf>,
    /// A scenario file (TOML) to run instead of the paper's protocols.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// The users' calibration: true (their own T-pose), general-height (the
    /// general model with the user's height) or general (average adult).
    #[arg(long, default_value = "true")]
    calibration: String,
    /// Keypoint smoothing window N.
    #[arg(long, default_value_t = 10)]
    smooth: usize,
    /// Instead of the tables, sweep F1 against keypoint noise (Table 2,
    /// Exp1-3), against the user's distance from the building (Table 3 rows),
    /// or both (all), and draw it with --plot.
    #[arg(long, value_name = "noise|distance|all")]
    sweep: Option<String>,
    /// Where the sweep's PNG goes.
    #[arg(long, value_name = "FILE.png", default_value = "deixis-sweep.png")]
    plot: PathBuf,
    /// At pixel level: each trial rendered (rigged, clothed people in the
    /// protocol's scene) and run through the real perception (BlazePose, the
    /// window detector, the SLAM) before selection; each user is calibrated
    /// from rendered T-pose frames (--calibration does not apply).
    #[arg(long)]
    pixels: bool,
    /// With --pixels: stages replaced by their truth, comma-separated
    /// (pose, windows, map).
    #[arg(long, value_name = "LIST", default_value = "")]
    oracle: String,
    /// With --pixels: run every N-th clip (a user at one place) only.
    #[arg(long, value_name = "N", default_value_t = 1)]
    every: usize,
    /// With --pixels: frames rendered per gesture [default: the protocol's, 4-5 s at 16 fps].
    #[arg(long, value_name = "N")]
    gesture_frames: Option<usize>,
    /// With --pixels: frames of the initial 1 m slide (SLAM initialisation).
    #[arg(long, value_name = "N", default_value_t = 30)]
    slide_frames: usize,
    /// With --pixels: the BlazePose models' folder [default: $DEIXIS_MODELS, else models/].
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// With --pixels: inference runtime of the pose models, tract or ort.
    #[arg(long, default_value = "tract")]
    backend: deixis_vision::infer::Runtime,
    /// With --pixels: BlazePose's landmark model, heavy or full.
    #[arg(long, value_name = "MODEL", default_value = "heavy")]
    pose_model: deixis_vision::blazepose::LandmarkModel,
    /// With --pixels: leave every rendered frame as a PNG in
    /// DIR/<log>/<N>-<trial>/, a folder per clip (a user at one place), N
    /// its first frame's number among the user's frames (the log's time of
    /// a frame is its number over the frame rate) and <trial> its first
    /// trial; each user's calibration frames in DIR/<log>-calibration/. For
    /// `deixis perceive` on a clip, and `deixis draw --frames DIR/<log>` on
    /// the log (about 0.6 MB a frame).
    #[arg(long, value_name = "DIR")]
    write_frames: Option<PathBuf>,
    /// With --pixels: clips rendered and perceived at once [default: the
    /// number of cores]. The output is the same for any number.
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// With --pixels: each frame through an H.264 link (OpenH264, rate
    /// control at K kbit/s, a key frame each second) before perception, as a
    /// drone's video stream arrives; the calibration's frames too.
    #[arg(long, value_name = "K")]
    h264_kbps: Option<u32>,
    /// With --pixels: the upper-body refiner after BlazePose — `builtin`
    /// (the default here: trained on rendered people of other seeds), `off`
    /// (BlazePose's joints with the heavy model's corrections), or an ONNX
    /// file of `tools/train_refiner.py`. It places the neck, the shoulders
    /// and the mid-hip (README, "The upper-body refiner").
    #[arg(long, value_name = "builtin|off|FILE", default_value = "builtin")]
    refiner: String,
    /// With --pixels: whose wrists the log carries — `blazepose`, or
    /// `movenet` (MoveNet Thunder on the upper body, after the refiner;
    /// `scripts/fetch-models.sh` converts it; README, "A second network for
    /// the wrists").
    #[arg(long, value_name = "blazepose|movenet", default_value = "blazepose")]
    wrists: String,
    /// With --pixels: the shutter open for this fraction of the frame
    /// interval (0 to 1): frames of the slide, of the drone's drift and of
    /// a moving arm are each the mean of five renders along it (motion
    /// blur); 0, an instant.
    #[arg(long, value_name = "FRACTION", default_value_t = 0.0)]
    exposure: f64,
}

/// The most clips `--pixels` runs at once.
const MAX_JOBS: usize = 256;

fn pixel_options(a: &Args) -> Result<deixis_pipeline::pixels::PixelOptions> {
    let mut o = deixis_pipeline::pixels::PixelOptions::new(
        a.models
            .clone()
            .unwrap_or_else(deixis_vision::blazepose::default_model_dir),
    );
    for s in a.oracle.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        match s {
            "pose" => o.oracle.pose = true,
            "windows" => o.oracle.windows = true,
            "map" => o.oracle.map = true,
            other => bail!("unknown --oracle stage `{other}` (pose, windows, map)"),
        }
    }
    if a.every == 0 {
        bail!("--every must be at least 1");
    }
    if a.gesture_frames.is_some_and(|n| n == 0 || n > 10_000) || a.slide_frames > 10_000 {
        bail!("--gesture-frames must be 1 to 10000 and --slide-frames at most 10000");
    }
    if let Some(k) = a.h264_kbps.filter(|k| !(100..=100_000).contains(k)) {
        bail!("--h264-kbps {k}: must be 100 to 100000");
    }
    o.h264_kbps = a.h264_kbps;
    crate::io::in_range_f64("--exposure", a.exposure, 0.0, 1.0)?;
    o.exposure = a.exposure;
    o.refiner = match a.refiner.as_str() {
        "off" => None,
        r => {
            let m: deixis_vision::refine::RefinerModel =
                r.parse().map_err(|e: String| anyhow::anyhow!("--refiner: {e}"))?;
            // Refused here, before anything is rendered.
            deixis_vision::refine::Refiner::open(&m).map_err(|e| anyhow::anyhow!("--refiner: {e}"))?;
            Some(m)
        }
    };
    o.movenet_wrists = crate::io::movenet_wrists(&a.wrists, o.refiner.is_some(), &o.models)?;
    o.every = a.every;
    o.jobs = match a.jobs {
        Some(n) if n == 0 || n > MAX_JOBS => bail!("--jobs must be 1 to {MAX_JOBS}"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    o.gesture_frames = a.gesture_frames;
    o.slide_frames = a.slide_frames;
    o.backend = a.backend;
    o.pose_model = a.pose_model;
    o.seed = a.seed;
    Ok(o)
}

fn methods(s: &str) -> Result<Vec<Method>> {
    s.split(',')
        .filter(|m| !m.trim().is_empty())
        .map(|m| {
            Method::parse(m.trim()).with_context(|| format!("unknown method `{m}` (paper-2d, paper-3d, fused-ray)"))
        })
        .collect()
}

pub(crate) fn calibration_mode(s: &str) -> Result<CalibrationMode> {
    Ok(match s {
        "true" => CalibrationMode::True,
        "general-height" => CalibrationMode::GeneralWithHeight,
        "general" => CalibrationMode::General,
        other => bail!("unknown --calibration `{other}` (true, general-height, general)"),
    })
}

struct Outcome {
    protocol: Protocol,
    run: SimRun,
    decisions: Vec<(Method, Vec<Decision>)>,
    /// Each method's decisions scored against the truth (as `deixis eval`
    /// scores them), in the order of `decisions`.
    judged: Vec<Judgement>,
    /// At pixel level: the stages against the rendered truth.
    account: Option<deixis_pipeline::pixels::StageAccount>,
}

fn progress_bar(total: usize, label: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(total as u64);
    pb.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    if let Ok(style) = indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} trials") {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_prefix(label.to_string());
    pb
}

fn simulate(
    p: Protocol,
    seed: u64,
    mode: CalibrationMode,
    ms: &[Method],
    smooth: usize,
    started: Instant,
) -> Result<Outcome> {
    let pb = progress_bar(p.trials.len(), &p.name);
    let run = protocol::run(&p, seed, mode, |i, _| {
        // Show the bar only when the run is slow enough to need it.
        if started.elapsed().as_secs_f64() > 1.0 && pb.is_hidden() {
            pb.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        }
        pb.set_position(i as u64);
    });
    pb.finish_and_clear();
    decide_all(p, run, None, ms, smooth)
}

fn simulate_pixels(
    p: Protocol,
    o: &deixis_pipeline::pixels::PixelOptions,
    ms: &[Method],
    smooth: usize,
) -> Result<Outcome> {
    let pb = progress_bar(0, &format!("{} (pixels)", p.name));
    pb.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    if let Ok(style) = indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} clips") {
        pb.set_style(style.progress_chars("=> "));
    }
    let r = deixis_pipeline::pixels::run(&p, o, |i, n| {
        pb.set_length(n as u64);
        pb.set_position(i as u64);
    })?;
    pb.finish_and_clear();
    decide_all(p, r.run, Some(r.account), ms, smooth)
}

fn decide_all(
    p: Protocol,
    run: SimRun,
    account: Option<deixis_pipeline::pixels::StageAccount>,
    ms: &[Method],
    smooth: usize,
) -> Result<Outcome> {
    let decisions: Vec<(Method, Vec<Decision>)> = ms
        .iter()
        .map(|&m| {
            (
                m,
                decide(
                    &run,
                    SelectOptions {
                        method: m,
                        smooth,
                        window_s: 4.0,
                    },
                ),
            )
        })
        .collect();
    let mut judged = Vec::with_capacity(decisions.len());
    for (m, d) in &decisions {
        let j = judge_decisions(&run.truth, d).with_context(|| format!("{}: scoring {}", p.name, m.name()))?;
        judged.push(j);
    }
    Ok(Outcome {
        protocol: p,
        run,
        decisions,
        judged,
        account,
    })
}

fn columns_for(p: &Protocol) -> Vec<Column> {
    match p.name.as_str() {
        "table2" => table2_columns(),
        "table3" => table3_columns(),
        _ => {
            let mut exps: Vec<String> = p.trials.iter().map(|t| t.0.experiment.clone()).collect();
            exps.sort();
            exps.dedup();
            let mut cols: Vec<Column> = exps
                .iter()
                .map(|e| Column {
                    label: e.clone(),
                    paper_method: Method::Paper3d,
                    paper: Default::default(),
                    experiments: vec![e.clone()],
                    row: None,
                })
                .collect();
            cols.push(Column {
                label: "all".into(),
                paper_method: Method::Paper3d,
                paper: Default::default(),
                experiments: vec![],
                row: None,
            });
            cols
        }
    }
}

fn scores(o: &Outcome, col: &Column) -> Vec<(Method, Confusion)> {
    o.decisions
        .iter()
        .zip(&o.judged)
        .map(|((m, _), j)| (*m, j.confusion(&o.run.truth, |t| col.keeps(t))))
        .collect()
}

/// Each method's score without the pointing trials whose wrist the body
/// hides (what a pose stage can see at all), beside all trials.
/// (`deixis eval --by arm` gives the same split from the written truth.)
fn in_sight(o: &Outcome) -> String {
    let hidden = |t: &deixis_core::log::Truth| t.arm_hidden == Some(true);
    let mut s = format!(
        "With the pointing arm in sight ({} of {} trials; the others' wrist is hidden by the body in most frames):",
        o.run.truth.iter().filter(|t| !hidden(t)).count(),
        o.run.truth.len()
    );
    for ((m, _), j) in o.decisions.iter().zip(&o.judged) {
        let all = j.confusion(&o.run.truth, |_| true);
        let seen = j.confusion(&o.run.truth, |t| !hidden(t));
        s.push_str(&format!(
            "\n  {:<10} F1 {} in sight (TP/TN/FP/FN {}/{}/{}/{}), {} over all",
            m.name(),
            fmt(seen.f1()),
            seen.tp,
            seen.tn,
            seen.fp,
            seen.fn_,
            fmt(all.f1())
        ));
    }
    s
}

fn print_tables(o: &Outcome, ours: Method) -> String {
    let cols = columns_for(&o.protocol);
    let title = match o.protocol.name.as_str() {
        "table2" => "Table 2 (simulation): paper's figure | paper's method as we run it | ours".to_string(),
        "table3" => {
            "Table 3 (real world, here simulated): paper's figure | paper's method as we run it | ours".to_string()
        }
        n => format!("Scenario `{n}`"),
    };
    let mut s = format!("{title}\n");
    let mut rows = vec![vec![
        "column".to_string(),
        "trials".into(),
        "method".into(),
        "F1".into(),
        "MCC".into(),
        "accuracy".into(),
        "precision".into(),
        "recall".into(),
        "TP/TN/FP/FN".into(),
    ]];
    for col in &cols {
        let sc = scores(o, col);
        let trials = sc.first().map_or(0, |x| x.1.total());
        let mut first = true;
        let mut push =
            |method: String, f1: String, mcc: String, acc: String, pr: String, rc: String, counts: String| {
                rows.push(vec![
                    if first { col.label.clone() } else { String::new() },
                    if first { trials.to_string() } else { String::new() },
                    method,
                    f1,
                    mcc,
                    acc,
                    pr,
                    rc,
                    counts,
                ]);
                first = false;
            };
        if o.protocol.name == "table2" || o.protocol.name == "table3" {
            let p = &col.paper;
            push(
                "paper (published)".into(),
                fmt(p.f1),
                fmt(p.mcc),
                fmt(p.accuracy),
                fmt(p.precision),
                fmt(p.recall),
                String::new(),
            );
        }
        for (m, c) in &sc {
            if *m != col.paper_method && *m != ours {
                continue;
            }
            if o.protocol.name == "table3" && *m == ours && col.paper_method == Method::Paper2d {
                continue;
            }
            push(
                m.name().to_string(),
                fmt(c.f1()),
                fmt(c.mcc()),
                fmt(c.accuracy()),
                fmt(c.precision()),
                fmt(c.recall()),
                format!("{}/{}/{}/{}", c.tp, c.tn, c.fp, c.fn_),
            );
        }
    }
    s.push_str(&table(&rows));
    s.push_str(&verdict(o, &cols, ours));
    s
}

fn verdict(o: &Outcome, cols: &[Column], ours: Method) -> String {
    let pooled = match o.protocol.name.as_str() {
        "table2" => cols.iter().find(|c| c.label == "Exp123"),
        "table3" => cols.iter().find(|c| c.label == "3D AllRows"),
        _ => cols.last(),
    };
    let Some(col) = pooled else { return String::new() };
    let sc = scores(o, col);
    if o.run.truth.iter().all(|t| t.window.is_none()) {
        // Nobody points at a window: what counts is saying none.
        let mut v = format!("Verdict ({}, {} trials, none meant):", col.label, o.run.truth.len());
        for (m, c) in &sc {
            v.push_str(&format!(
                " {} decided none in {} ({:.1}%);",
                m.name(),
                c.tn,
                100.0 * c.tn as f64 / c.total().max(1) as f64
            ));
        }
        v.pop();
        v.push_str(".\n");
        return v;
    }
    let get = |m: Method| sc.iter().find(|x| x.0 == m).and_then(|x| x.1.f1());
    let (Some(ourf), paper_run, paper_pub) = (get(ours), get(Method::Paper3d), col.paper.f1) else {
        return String::new();
    };
    let mut v = format!(
        "Verdict ({}, {} trials): {} reaches F1 {:.2}",
        col.label,
        sc.first().map_or(0, |x| x.1.total()),
        ours.name(),
        ourf
    );
    if let Some(p) = paper_run {
        v.push_str(&format!(", paper-3d as we run it {p:.2}"));
    }
    if let Some(p) = paper_pub {
        v.push_str(&format!(", the paper published {p:.2}"));
    }
    v.push_str(".\n");
    if let Some((_, c)) = sc.iter().find(|x| x.0 == Method::Paper3d) {
        let misses = c.fn_ + c.fp;
        if misses > 0 {
            v.push_str(&format!(
                "paper-3d misses {misses} of {} trials, {} of them by saying none: its T_P (Eq. 15) starts at the elbow's\nimage position without the perspective shift and mixes pixel scales taken at 3 m and at the user's\ndistance, so it lands off every box unless the user stands 3 m away at the image centre.\n",
                c.total(),
                c.fn_
            ));
        }
    }
    v
}

fn json(o: &Outcome) -> serde_json::Value {
    let cols = columns_for(&o.protocol);
    let cols: Vec<serde_json::Value> = cols
        .iter()
        .map(|c| {
            let methods: serde_json::Map<String, serde_json::Value> = scores(o, c).iter().map(|(m, cf)| (m.name().to_string(), metrics_json(cf))).collect();
            serde_json::json!({
                "column": c.label,
                "paper_method": c.paper_method.name(),
                "paper": {"f1": c.paper.f1, "mcc": c.paper.mcc, "accuracy": c.paper.accuracy, "precision": c.paper.precision, "recall": c.paper.recall},
                "methods": methods,
            })
        })
        .collect();
    serde_json::json!({"protocol": o.protocol.name, "trials": o.run.truth.len(), "columns": cols})
}

/// Stages the logs, truth and decisions of `o` in `dir`.
fn write_dir(outputs: &mut Outputs, dir: &std::path::Path, o: &Outcome) -> Result<()> {
    for (name, log) in &o.run.logs {
        outputs.text(&dir.join(format!("{name}.jsonl")), &crate::io::log_text(log)?)?;
    }
    let mut t = String::new();
    for tr in &o.run.truth {
        t.push_str(&truth_to_json(tr));
        t.push('\n');
    }
    outputs.text(&dir.join(format!("{}-truth.jsonl", o.protocol.name)), &t)?;
    for (m, ds) in &o.decisions {
        let mut s = String::new();
        for d in ds {
            s.push_str(&decision_to_json(d));
            s.push('\n');
        }
        outputs.text(
            &dir.join(format!("{}-decisions-{}.jsonl", o.protocol.name, m.name())),
            &s,
        )?;
    }
    Ok(())
}

fn sweep(a: &Args, ms: &[Method]) -> Result<()> {
    let which = a.sweep.as_deref().unwrap_or("all");
    let mut sweeps = Vec::new();
    if which == "noise" || which == "all" {
        sweeps.push(deixis_sim::experiment::sweep_noise(
            ms,
            &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            a.repeat,
            a.seed,
        )?);
    }
    if which == "distance" || which == "all" {
        sweeps.push(deixis_sim::experiment::sweep_distance(ms, a.repeat, a.seed)?);
    }
    if sweeps.is_empty() {
        bail!("unknown --sweep `{which}` (noise, distance, all)");
    }
    if a.json {
        let v: Vec<serde_json::Value> = sweeps
            .iter()
            .map(|s| {
                let f1: serde_json::Map<String, serde_json::Value> =
                    s.f1.iter()
                        .map(|(m, y)| (m.name().to_string(), serde_json::json!(y)))
                        .collect();
                serde_json::json!({"x": s.x_label, "xs": s.xs, "trials": s.trials, "f1": f1})
            })
            .collect();
        crate::io::out(&format!(
            "{}\n",
            serde_json::json!({"seed": a.seed, "repeat": a.repeat, "sweeps": v})
        ))?;
    } else {
        for s in &sweeps {
            let mut rows = vec![std::iter::once(s.x_label.clone())
                .chain(std::iter::once("trials".to_string()))
                .chain(s.f1.iter().map(|(m, _)| format!("F1 {}", m.name())))
                .collect::<Vec<_>>()];
            for (i, x) in s.xs.iter().enumerate() {
                let mut r = vec![format!("{x}"), s.trials[i].to_string()];
                r.extend(s.f1.iter().map(|(_, y)| fmt(y[i])));
                rows.push(r);
            }
            crate::io::out(&format!("{}\n", table(&rows)))?;
        }
    }
    let mut outputs = Outputs::new();
    outputs.stage_as(&a.plot, Some("png"), |tmp| {
        crate::plot::sweeps_png(
            tmp,
            &sweeps,
            &format!("deixis: F1 of each method (seed {}, {} repeat(s))", a.seed, a.repeat),
        )
    })?;
    outputs.commit()?;
    eprintln!("deixis: wrote {}", a.plot.display());
    Ok(())
}

pub fn run(a: Args) -> Result<()> {
    let started = Instant::now();
    let ms = methods(&a.methods)?;
    if ms.is_empty() {
        bail!("--methods lists no method");
    }
    if a.repeat == 0 || a.repeat > 1000 {
        bail!("--repeat must be 1 to 1000");
    }
    if a.sweep.is_some() {
        return sweep(&a, &ms);
    }
    let mode = calibration_mode(&a.calibration)?;
    let ours = if ms.contains(&Method::FusedRay) {
        Method::FusedRay
    } else {
        *ms.last().unwrap_or(&Method::Paper3d)
    };
    let protocols: Vec<Protocol> = if let Some(path) = &a.scenario {
        let text = crate::io::read(path)?;
        vec![deixis_sim::scenario::parse(&text)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
            .protocol(a.repeat)]
    } else {
        match a.protocol.as_str() {
            "table2" => vec![protocol::table2(a.repeat)],
            "table3" => vec![protocol::table3(a.repeat, a.seed)],
            "all" => vec![protocol::table2(a.repeat), protocol::table3(a.repeat, a.seed)],
            "gestures" => vec![protocol::gestures(a.repeat, a.seed)],
            other => bail!("unknown --protocol `{other}` (table2, table3, all, gestures)"),
        }
    };
    SelectOptions {
        method: ours,
        smooth: a.smooth,
        window_s: 4.0,
    }
    .check()
    .map_err(anyhow::Error::msg)?;
    let mut outputs = Outputs::new();
    if let Some(dir) = &a.write {
        outputs.folder(dir)?;
    }
    let mut outs = Vec::new();
    let mut pixels = if a.pixels { Some(pixel_options(&a)?) } else { None };
    if let (Some(o), Some(dir)) = (pixels.as_mut(), &a.write_frames) {
        o.frames_dir = Some(outputs.new_folder(dir)?);
    }
    for p in protocols {
        outs.push(match &pixels {
            Some(o) => simulate_pixels(p, o, &ms, a.smooth)?,
            None => simulate(p, a.seed, mode, &ms, a.smooth, started)?,
        });
    }
    if let Some(dir) = &a.write {
        for o in &outs {
            write_dir(&mut outputs, dir, o)?;
        }
    }
    // All or nothing: every file of --write (and --write-frames) at once.
    outputs.commit()?;
    if a.json {
        let v: Vec<serde_json::Value> = outs.iter().map(json).collect();
        crate::io::out(&format!(
            "{}\n",
            serde_json::json!({"seed": a.seed, "repeat": a.repeat, "calibration": a.calibration, "protocols": v})
        ))?;
    } else {
        for o in &outs {
            crate::io::out(&format!("{}\n", print_tables(o, ours)))?;
            if let Some(acc) = &o.account {
                crate::io::out(&format!(
                    "Stages at pixel level ({}, oracle: {}):\n{}\n\n",
                    o.protocol.name,
                    if a.oracle.is_empty() { "none" } else { &a.oracle },
                    acc.summary()
                ))?;
                crate::io::out(&format!("{}\n", in_sight(o)))?;
            }
        }
        crate::io::out(&format!(
            "seed {}, repeat {}, calibration {}; {:.2} s\n",
            a.seed,
            a.repeat,
            a.calibration,
            started.elapsed().as_secs_f64()
        ))?;
    }
    Ok(())
}
