//! The built-in window detector on the held-out photos of each source it
//! was trained from, through `deixis render --facades` and `deixis detect
//! --eval`: St Petersburg's validation photos, CMP's held-out fifth, and a
//! rendered set of another seed than the training set's.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use deixis_core::testdata;
use serde_json::Value;

/// One `deixis detect --eval … --json` run: a JSON line per folder.
fn eval(args: &[&str]) -> Vec<Value> {
    let mut all = vec!["detect", "--json", "--eval"];
    all.extend_from_slice(args);
    let o = common::deixis(&all);
    assert!(o.status.success(), "{}", common::stderr(&o));
    common::stdout(&o)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// What a row must hold: photos, windows, AP50, AP50:95 and the small
/// windows' AP50, measured (see the README's table).
struct Want {
    photos: u64,
    windows: u64,
    ap50: f64,
    ap50_95: f64,
    ap50_small: f64,
}

/// The detector and the tract backend are deterministic; the tolerance is
/// for another CPU's float rounding in the network, not for a retrained
/// model (that changes the figures, and then this table and the README's).
const AP_TOL: f64 = 0.01;

/// The same photos and windows as `base`, with other scores (AP50,
/// AP50:95, small windows' AP50).
const fn scores(base: &Want, ap50: f64, ap50_95: f64, ap50_small: f64) -> Want {
    Want {
        photos: base.photos,
        windows: base.windows,
        ap50,
        ap50_95,
        ap50_small,
    }
}

fn check(row: &Value, want: &Want) {
    let f = |k: &str| row[k].as_f64().unwrap();
    eprintln!("{row}");
    assert_eq!(row["images"].as_u64(), Some(want.photos), "{row}");
    assert_eq!(row["windows"].as_u64(), Some(want.windows), "{row}");
    assert!((f("ap50") - want.ap50).abs() < AP_TOL, "AP50 of {row}");
    assert!((f("ap50_95") - want.ap50_95).abs() < AP_TOL, "AP50:95 of {row}");
    let small = row["by_size"]["small"]["ap50"].as_f64().unwrap();
    assert!((small - want.ap50_small).abs() < AP_TOL, "small AP50 of {row}");
}

#[test]
fn the_detector_on_every_source_held_out() {
    let dir = tempfile::tempdir().unwrap();
    let rendered = dir.path().join("rendered");
    // The rendered held-out set: seed 2 (training used seed 1).
    let o = common::deixis(&[
        "render",
        "--facades",
        "150",
        "--seed",
        "2",
        "--out",
        rendered.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let spb = testdata::path("facades/val");
    let cmp = testdata::path("facades-cmp");
    let rows = eval(&[spb.to_str().unwrap(), "--truth-class", "0,4"]);
    check(&rows[0], &SPB_VAL);
    let rows = eval(&[cmp.to_str().unwrap(), "--held-out", "--truth-class", "0"]);
    assert_eq!(rows[0]["held_out"], true);
    check(&rows[0], &CMP_HELD_OUT);
    // One photo weighs most on CMP's score (README, "One photo in 75"): a
    // glass tower whose 311 windows are 7 px high at the default, 29 of them
    // found at 0.5 (within 288², 2; the other 74 photos give AP50 0.881
    // there).
    let worst = &rows[0]["most_missed"][0];
    assert_eq!(worst["photo"], "cmp_b0045.jpg", "{}", rows[0]["most_missed"]);
    assert_eq!(worst["windows"].as_u64(), Some(311));
    let missed = worst["missed"].as_u64().unwrap();
    assert!((278..=286).contains(&missed), "{missed} of 311 missed (measured: 282)");
    let rows = eval(&[rendered.to_str().unwrap(), "--truth-class", "0"]);
    check(&rows[0], &RENDERED);
    // The same with a 2 × 2 grid of tiles besides the whole photo (small
    // windows seen 1.5× larger), within the 288² the model was trained at
    // (the default until stop 38), and with the whole photo within a 384²
    // input (`--input-side 384`: one pass, 1.2× larger than at the
    // built-in 320).
    for (option, [spb_want, rendered_want, cmp_want]) in [
        (
            ["--tiles", "2"],
            [&SPB_VAL_TILES2, &RENDERED_TILES2, &CMP_HELD_OUT_TILES2],
        ),
        (
            ["--input-side", "288"],
            [&SPB_VAL_SIDE288, &RENDERED_SIDE288, &CMP_HELD_OUT_SIDE288],
        ),
        (
            ["--input-side", "384"],
            [&SPB_VAL_SIDE384, &RENDERED_SIDE384, &CMP_HELD_OUT_SIDE384],
        ),
    ] {
        // Two folders in one run, a row each.
        let mut args = vec![
            spb.to_str().unwrap(),
            rendered.to_str().unwrap(),
            "--truth-class",
            "0,4",
        ];
        args.extend(option);
        let rows = eval(&args);
        check(&rows[0], spb_want);
        check(&rows[1], rendered_want);
        let mut args = vec![cmp.to_str().unwrap(), "--held-out", "--truth-class", "0"];
        args.extend(option);
        check(&eval(&args)[0], cmp_want);
    }
}

/// Measured with the shipped weights (sha256 94fa6997…, stop 35: stop 32's
/// command with CMP's four fifths counted twice and 45 epochs), each photo
/// in the input of 320² pixels that shows it largest (the built-in budget
/// since stop 38). Within 288² (the training side, the budget until then),
/// below. The same within 288² at 30
/// epochs (sha256 ba4a4e7a…): 0.878 / 0.509 / 0.687, 0.775 / 0.431 /
/// 0.689, 0.912 / 0.521 / 0.874. Stop 32's weights (sha256
/// d8757f34…, the stop-15 command with `--dusk 0.15`): 0.878 / 0.510 /
/// 0.688, 0.750 / 0.402 / 0.668, 0.905 / 0.510 / 0.864. The weights before
/// them (sha256 5e642511…,
/// the stop-15 weights re-exported with a free input size): 0.876 / 0.515 /
/// 0.707, 0.746 / 0.400 / 0.670, 0.917 / 0.522 / 0.885; in a 288 square
/// (sha256 1ea358f0…): 0.879 / 0.498 / 0.693, 0.718 / 0.370 / 0.632, 0.872 /
/// 0.477 / 0.816; the model trained on St Petersburg alone: 0.868 / 0.483 /
/// 0.234.
const SPB_VAL: Want = Want {
    photos: 57,
    windows: 507,
    ap50: 0.876,
    ap50_95: 0.528,
    ap50_small: 0.669,
};
const CMP_HELD_OUT: Want = Want {
    photos: 75,
    windows: 2709,
    ap50: 0.843,
    ap50_95: 0.475,
    ap50_small: 0.794,
};
const RENDERED: Want = Want {
    photos: 150,
    windows: 4267,
    ap50: 0.947,
    ap50_95: 0.572,
    ap50_small: 0.927,
};

/// `--input-side 288`, the same weights within the side they were trained
/// at: CMP 0.002 under its bar, because of one photo (README, "One photo in
/// 75").
const SPB_VAL_SIDE288: Want = scores(&SPB_VAL, 0.878, 0.519, 0.737);
const CMP_HELD_OUT_SIDE288: Want = scores(&CMP_HELD_OUT, 0.798, 0.450, 0.725);
const RENDERED_SIDE288: Want = scores(&RENDERED, 0.929, 0.545, 0.900);

/// `--tiles 2` at the default 320², measured with the same weights: all
/// three bars met (within 288²: 0.880 / 0.525 / 0.688, 0.871 / 0.496 /
/// 0.832, 0.971 / 0.606 / 0.964; there at 30
/// epochs 0.867 / 0.506 / 0.707, 0.826 / 0.456 / 0.761, 0.959 / 0.580 /
/// 0.953; stop 32's: 0.868 / 0.507 /
/// 0.706, 0.799 / 0.438 / 0.737, 0.957 / 0.567 / 0.947; the weights before
/// them: 0.867 / 0.508 / 0.694, 0.800 / 0.437 / 0.739, 0.967 / 0.585 /
/// 0.961).
const SPB_VAL_TILES2: Want = scores(&SPB_VAL, 0.875, 0.528, 0.668);
const CMP_HELD_OUT_TILES2: Want = scores(&CMP_HELD_OUT, 0.862, 0.496, 0.814);
const RENDERED_TILES2: Want = scores(&RENDERED, 0.972, 0.608, 0.972);

/// `--input-side 384`, measured with the same weights: all three bars met
/// in one pass (at 30 epochs 0.853 / 0.496 / 0.709, 0.827 / 0.455 / 0.769,
/// 0.956 / 0.571 / 0.950; stop 32's: 0.855 / 0.501 / 0.691, 0.778 / 0.431 / 0.706,
/// 0.955 / 0.561 / 0.948; the weights before them: 0.864 / 0.502 / 0.699,
/// 0.814 / 0.439 / 0.761, 0.959 / 0.580 / 0.954).
const SPB_VAL_SIDE384: Want = scores(&SPB_VAL, 0.869, 0.526, 0.667);
const CMP_HELD_OUT_SIDE384: Want = scores(&CMP_HELD_OUT, 0.865, 0.496, 0.826);
const RENDERED_SIDE384: Want = scores(&RENDERED, 0.967, 0.600, 0.955);
