#!/usr/bin/env python3
"""Joint-by-joint attribution of a pixel-level run's loss, on the logs that
`deixis simulate --pixels --write DIR` leaves.

Two runs of the same clips, one through the real chain (REAL) and one with
`--oracle pose` (ORACLE), render the same frames, so a log can take some
joints from one and the rest from the other. Python's standard library only.

    swap_joints.py swap REAL ORACLE OUT --joints 4,7
        Copies REAL's logs to OUT with the BODY_25 joints named taken from
        ORACLE's frame by frame (the header, and so the calibration, stays
        REAL's unless `--calibration`, which takes ORACLE's calibration, the
        rig's T-pose joints). `--shoulders-along` instead moves each shoulder along REAL's
        shoulder line to where ORACLE's lies on it (the width alone). Then
        `deixis select --log OUT/<log> --method fused-ray` per user log and
        `deixis eval --decisions D --truth OUT/<truth> --by arm`.

    swap_joints.py errors REAL ORACLE
        Per user, over the trials meant for a window with the pointing arm in
        sight: the median over each trial's frames of the error of the
        pointing shoulder -> wrist vector (x, y, in torso lengths, before the
        log's corrections), the spread of those medians within the user, the
        pointing shoulder's error along the shoulder line (+ outwards), and
        the shoulder width over the torso in the gestures and in the T-pose,
        the rig's against the pipeline's.

Exits with 2 and one line on stderr if the two runs' logs do not pair up
(another protocol, other clips, a log cut short). `swap` reads and checks
every log before it writes, writes each file beside its name and renames it
over, and refuses to write over anything but a regular file (a FIFO, a
device, a folder), so a failed or interrupted run leaves no half-written log.
"""
import argparse
import glob
import json
import math
import os
import statistics
import sys


def fail(msg):
    print(f"swap_joints.py: {msg}", file=sys.stderr)
    sys.exit(2)


def user_logs(d):
    logs = sorted(
        p
        for p in glob.glob(os.path.join(d, "table*.jsonl"))
        if "truth" not in p and "decisions" not in p and "-calibration" not in p
    )
    if not logs:
        fail(f"no logs of `simulate --pixels --write` in {d}")
    return logs


def read_lines(path):
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except OSError as e:
        fail(f"cannot read {path}: {e.strerror}")
    out = []
    for i, line in enumerate(lines, 1):
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as e:
            fail(f"{path} line {i}: not JSON ({e.msg})")
    return out


def paired(real, oracle):
    """(name, REAL's lines, ORACLE's lines) per user log, checked to pair."""
    for path in user_logs(real):
        name = os.path.basename(path)
        other = os.path.join(oracle, name)
        if not os.path.isfile(other):
            fail(f"{name} is in {real} but not in {oracle}")
        a, b = read_lines(path), read_lines(other)
        if len(a) != len(b):
            fail(f"{name}: {len(a)} lines in {real}, {len(b)} in {oracle}")
        for i, (x, y) in enumerate(zip(a[1:], b[1:]), 2):
            if x.get("t") != y.get("t") or x.get("trial") != y.get("trial"):
                fail(f"{name} line {i}: the two runs' frames differ in time or trial")
        yield name, a, b


def joint(k, j):
    """BODY_25 joint j of a flat keypoint list, or None when missing."""
    x, y, c = k[3 * j], k[3 * j + 1], k[3 * j + 2]
    return None if c <= 0 else (x, y, c)


def first_person(frame):
    people = frame.get("people") or []
    return people[0]["pose_keypoints_2d"] if people else None


def swap(args):
    joints = []
    if args.joints:
        try:
            joints = [int(s) for s in args.joints.split(",") if s.strip()]
        except ValueError:
            fail(f"--joints {args.joints}: BODY_25 indices, comma-separated")
        if any(not 0 <= j < 25 for j in joints):
            fail(f"--joints {args.joints}: each from 0 to 24")
    if not joints and not args.shoulders_along and not args.calibration:
        fail("give --joints, --shoulders-along or --calibration")
    if os.path.abspath(args.out) in (os.path.abspath(args.real), os.path.abspath(args.oracle)):
        fail("OUT must be another folder than REAL and ORACLE")
    # Everything read and checked first: a mismatch writes nothing.
    pairs = list(paired(args.real, args.oracle))
    outputs = []
    for name, a, b in pairs:
        out = [a[0]]
        if args.calibration:
            if "calibration" not in b[0]:
                fail(f"{name}: ORACLE's header has no calibration")
            a[0]["calibration"] = b[0]["calibration"]
        for fa, fb in zip(a[1:], b[1:]):
            ka, kb = first_person(fa), first_person(fb)
            if ka is not None and kb is not None:
                for j in joints:
                    ka[3 * j : 3 * j + 3] = kb[3 * j : 3 * j + 3]
                if args.shoulders_along:
                    move_shoulders_along(ka, kb)
            out.append(fa)
        outputs.append((name, "".join(json.dumps(x) + "\n" for x in out)))
    for p in glob.glob(os.path.join(args.real, "*truth.jsonl")):
        with open(p, encoding="utf-8") as f:
            outputs.append((os.path.basename(p), f.read()))
    os.makedirs(args.out, exist_ok=True)
    for name, _ in outputs:
        dest = os.path.join(args.out, name)
        if os.path.lexists(dest) and not (os.path.isfile(dest) and not os.path.islink(dest)):
            fail(f"{dest} exists and is not a regular file: not replaced")
    for name, text in outputs:
        dest = os.path.join(args.out, name)
        tmp = dest + ".part"
        try:
            with open(tmp, "x", encoding="utf-8") as f:
                f.write(text)
            os.replace(tmp, dest)
        except FileExistsError:
            fail(f"{tmp} is in the way: remove it")
        except BaseException:
            if os.path.isfile(tmp):
                os.remove(tmp)
            raise
    print(f"written to {args.out}")


def move_shoulders_along(ka, kb):
    """Moves each shoulder of ka along ka's shoulder line to where kb's
    shoulder lies on it."""
    for s, o in ((2, 5), (5, 2)):
        ps, po, ts = joint(ka, s), joint(ka, o), joint(kb, s)
        if ps is None or po is None or ts is None:
            continue
        ux, uy = ps[0] - po[0], ps[1] - po[1]
        n = math.hypot(ux, uy)
        if n < 1e-9:
            continue
        ux, uy = ux / n, uy / n
        d = (ts[0] - ps[0]) * ux + (ts[1] - ps[1]) * uy
        ka[3 * s] += d * ux
        ka[3 * s + 1] += d * uy


def width(k):
    n, h, r, l = joint(k, 1), joint(k, 8), joint(k, 2), joint(k, 5)
    if None in (n, h, r, l):
        return None
    t = math.hypot(n[0] - h[0], n[1] - h[1])
    return math.hypot(r[0] - l[0], r[1] - l[1]) / t if t > 1e-9 else None


def errors(args):
    truth_files = glob.glob(os.path.join(args.real, "*truth.jsonl"))
    if len(truth_files) != 1:
        fail(f"expected one truth file in {args.real}, found {len(truth_files)}")
    truth = {t["trial"]: t for t in read_lines(truth_files[0])}
    med = statistics.median
    print("user  trials  vector error x, y: median (spread)   shoulder along line   width gestures real/rig   T-pose real/rig")
    for name, a, b in paired(args.real, args.oracle):
        per_trial, along, wa, wb = {}, [], [], []
        for fa, fb in zip(a[1:], b[1:]):
            tr = truth.get(fa.get("trial"))
            if tr is None or tr.get("window") is None or tr.get("arm_hidden"):
                continue
            ka, kb = first_person(fa), first_person(fb)
            if ka is None or kb is None:
                continue
            n, h = joint(kb, 1), joint(kb, 8)
            if n is None or h is None:
                continue
            tor = math.hypot(n[0] - h[0], n[1] - h[1])
            # The pointing arm: the rig's higher wrist.
            rw, lw = joint(kb, 4), joint(kb, 7)
            if rw is None or lw is None:
                continue
            s, w, o = (2, 4, 5) if rw[1] < lw[1] else (5, 7, 2)
            ps, pw, ts, tw, to = joint(ka, s), joint(ka, w), joint(kb, s), joint(kb, w), joint(kb, o)
            if None in (ps, pw, ts, tw, to) or tor < 1e-9:
                continue
            ex = ((pw[0] - ps[0]) - (tw[0] - ts[0])) / tor
            ey = ((pw[1] - ps[1]) - (tw[1] - ts[1])) / tor
            per_trial.setdefault(fa["trial"], []).append((ex, ey))
            ux, uy = ts[0] - to[0], ts[1] - to[1]
            m = math.hypot(ux, uy)
            if m > 1e-9:
                along.append(((ps[0] - ts[0]) * ux + (ps[1] - ts[1]) * uy) / m / tor)
            for k, acc in ((ka, wa), (kb, wb)):
                v = width(k)
                if v is not None:
                    acc.append(v)
        if not per_trial:
            continue
        xs = [med(e[0] for e in v) for v in per_trial.values()]
        ys = [med(e[1] for e in v) for v in per_trial.values()]
        ca, cb = (h[0].get("calibration", {}).get("pose_keypoints_2d") for h in (a, b))
        wca, wcb = (width(c) if c else None for c in (ca, cb))
        tp = "-" if wca is None or wcb is None else f"{wca:.3f}/{wcb:.3f}"
        fmt = lambda v: "-" if not v else f"{med(v):.3f}"
        al = "-" if not along else f"{med(along):+.3f}"
        print(
            f"{name:20s} {len(per_trial):3d}  {med(xs):+.3f} ({statistics.pstdev(xs):.3f}), {med(ys):+.3f} ({statistics.pstdev(ys):.3f})"
            f"   {al}   {fmt(wa)}/{fmt(wb)}   {tp}"
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("swap", help="REAL's logs with ORACLE's joints")
    s.add_argument("real")
    s.add_argument("oracle")
    s.add_argument("out")
    s.add_argument("--joints", help="BODY_25 indices to take from ORACLE, e.g. 4,7")
    s.add_argument("--shoulders-along", action="store_true", help="move the shoulders along REAL's shoulder line to ORACLE's")
    s.add_argument("--calibration", action="store_true", help="ORACLE's calibration in REAL's header")
    e = sub.add_parser("errors", help="per user, the pointing arm's error against ORACLE")
    e.add_argument("real")
    e.add_argument("oracle")
    a = ap.parse_args()
    swap(a) if a.cmd == "swap" else errors(a)


if __name__ == "__main__":
    main()
