//! MAVLink 2 to the autopilot (common dialect), from a thread of its own:
//! a heartbeat a second as an onboard computer, and, once the user has
//! confirmed a decision, the window as the region of interest
//! (`COMMAND_INT` / `MAV_CMD_DO_SET_ROI_LOCATION`) and the stand-off point
//! in front of it (`SET_POSITION_TARGET_LOCAL_NED`, position only), both in
//! `MAV_FRAME_BODY_OFFSET_NED`: metres from the drone, forward, right, down.
//! The autopilot's heartbeats and acknowledgements are logged as events.
//! A link that fails is opened again every second; a command waiting for
//! it is kept and sent then, never dropped.

use super::Events;
use ::mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState, MavType, PositionTargetTypemask,
    COMMAND_INT_DATA, HEARTBEAT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use ::mavlink::{MavConnection, MavHeader};
use serde_json::json;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Our system id: the vehicle's (1), as a component of it.
pub const SYSTEM_ID: u8 = 1;
/// Our component id: `MAV_COMP_ID_ONBOARD_COMPUTER`.
pub const COMPONENT_ID: u8 = 191;

/// A confirmed target, in the drone's body frame (FRD), metres.
#[derive(Debug, Clone)]
pub struct Order {
    /// The hold that decided it.
    pub hold: String,
    /// The window's centre.
    pub roi: [f64; 3],
    /// Where to fly: short of the window.
    pub setpoint: [f64; 3],
}

/// The link's thread.
pub struct Autopilot {
    tx: Option<mpsc::Sender<Order>>,
    handle: Option<std::thread::JoinHandle<()>>,
    stop: Arc<AtomicBool>,
}

type Conn = Arc<::mavlink::Connection<MavMessage>>;

/// Checks a link address: `udpout:HOST:PORT`, `tcpout:HOST:PORT`,
/// `serial:DEV:BAUD` (and mavlink's `udpin:`, `tcpin:`, `udpbcast:`).
pub fn check_address(a: &str) -> Result<(), String> {
    let ok = ["udpout:", "udpin:", "udpbcast:", "tcpout:", "tcpin:", "serial:"]
        .iter()
        .any(|p| {
            a.strip_prefix(p).is_some_and(|rest| {
                rest.rsplit_once(':')
                    .is_some_and(|(h, p)| !h.is_empty() && p.parse::<u32>().is_ok())
            })
        });
    if ok {
        Ok(())
    } else {
        Err(format!(
            "--mavlink {a}: not a MAVLink link (udpout:HOST:PORT, tcpout:HOST:PORT or serial:DEV:BAUD)"
        ))
    }
}

fn header(seq: u8) -> MavHeader {
    MavHeader {
        system_id: SYSTEM_ID,
        component_id: COMPONENT_ID,
        sequence: seq,
    }
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// The two messages of an order, for the autopilot `target`. The frame is
/// `MAV_FRAME_BODY_OFFSET_NED` (9), one of the four that
/// `SET_POSITION_TARGET_LOCAL_NED` takes and the one PX4 and ArduPilot both
/// read as an offset from the vehicle; MAVLink marks it superseded by
/// `MAV_FRAME_BODY_FRD`, which that message does not list.
#[allow(deprecated)]
pub fn messages(o: &Order, target: u8, time_boot_ms: u32) -> [MavMessage; 2] {
    let roi = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        // Local frames: metres × 1e4.
        x: (o.roi[0] * 1e4).round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32,
        y: (o.roi[1] * 1e4).round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32,
        z: o.roi[2] as f32,
        command: MavCmd::MAV_CMD_DO_SET_ROI_LOCATION,
        target_system: target,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_BODY_OFFSET_NED,
        current: 0,
        autocontinue: 0,
    });
    let ignore = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
    let go = MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        x: o.setpoint[0] as f32,
        y: o.setpoint[1] as f32,
        z: o.setpoint[2] as f32,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: 0.0,
        yaw_rate: 0.0,
        type_mask: ignore,
        target_system: target,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_BODY_OFFSET_NED,
    });
    [roi, go]
}

impl Autopilot {
    /// Starts the link's thread on `address`.
    pub fn start(address: String, events: Events) -> Autopilot {
        let (tx, rx) = mpsc::channel::<Order>();
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        let handle = std::thread::spawn(move || run(&address, &rx, &events, &stop2));
        Autopilot {
            tx: Some(tx),
            handle: Some(handle),
            stop,
        }
    }

    /// Queues a confirmed order (sent as soon as the link is up).
    pub fn send(&self, o: Order) -> bool {
        self.tx.as_ref().is_some_and(|t| t.send(o).is_ok())
    }
}

impl Drop for Autopilot {
    fn drop(&mut self) {
        // Orders already queued go out before the thread ends.
        self.tx = None;
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn connect(address: &str, events: &Events, target: &Arc<AtomicU8>, failed: &mut bool) -> Option<Conn> {
    match ::mavlink::connect::<MavMessage>(address) {
        Ok(mut c) => {
            c.set_protocol_version(::mavlink::MavlinkVersion::V2);
            let c: Conn = Arc::new(c);
            events.emit(json!({"event": "mavlink", "link": address, "status": "open"}));
            *failed = false;
            let r = c.clone();
            let ev = events.clone();
            let tg = target.clone();
            std::thread::spawn(move || listen(&r, &ev, &tg));
            Some(c)
        }
        Err(e) => {
            if !*failed {
                events.emit(json!({"event": "mavlink", "link": address, "status": "failed", "error": e.to_string()}));
                *failed = true;
            }
            None
        }
    }
}

/// Reads the autopilot's messages until the link fails.
fn listen(c: &Conn, events: &Events, target: &Arc<AtomicU8>) {
    let mut seen = false;
    loop {
        match c.recv() {
            Ok((h, MavMessage::HEARTBEAT(hb))) => {
                if hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID {
                    target.store(h.system_id, Ordering::SeqCst);
                    if !seen {
                        seen = true;
                        events.emit(json!({"event": "autopilot", "system": h.system_id,
                            "component": h.component_id, "autopilot": format!("{:?}", hb.autopilot)}));
                    }
                }
            }
            Ok((h, MavMessage::COMMAND_ACK(a))) => {
                events.emit(
                    json!({"event": "ack", "system": h.system_id, "command": format!("{:?}", a.command),
                    "result": format!("{:?}", a.result), "accepted": a.result == MavResult::MAV_RESULT_ACCEPTED}),
                );
            }
            Ok(_) => {}
            Err(::mavlink::error::MessageReadError::Io(e))
                if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(::mavlink::error::MessageReadError::Io(_)) => return,
            // A malformed message is skipped.
            Err(_) => {}
        }
    }
}

fn run(address: &str, rx: &mpsc::Receiver<Order>, events: &Events, stop: &AtomicBool) {
    let started = Instant::now();
    let target = Arc::new(AtomicU8::new(1));
    let mut conn: Option<Conn> = None;
    let mut failed = false;
    let mut pending: std::collections::VecDeque<Order> = std::collections::VecDeque::new();
    let mut seq = 0u8;
    let mut next_beat = Instant::now();
    let mut closed = false;
    loop {
        if conn.is_none() {
            conn = connect(address, events, &target, &mut failed);
        }
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(o) => pending.push_back(o),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => closed = true,
        }
        let Some(c) = conn.clone() else {
            if closed || stop.load(Ordering::SeqCst) {
                // Shutting down with the link down: say what did not go out.
                for o in &pending {
                    events.emit(json!({"event": "command", "hold": o.hold, "status": "not sent: no link"}));
                }
                return;
            }
            std::thread::sleep(Duration::from_millis(900));
            continue;
        };
        let mut broken = false;
        if Instant::now() >= next_beat {
            seq = seq.wrapping_add(1);
            broken |= c.send(&header(seq), &heartbeat()).is_err();
            next_beat += Duration::from_secs(1);
        }
        while !broken {
            let Some(o) = pending.front().cloned() else { break };
            let ms = u32::try_from(started.elapsed().as_millis()).unwrap_or(u32::MAX);
            let tg = target.load(Ordering::SeqCst);
            let mut sent = true;
            for m in messages(&o, tg, ms) {
                seq = seq.wrapping_add(1);
                sent &= c.send(&header(seq), &m).is_ok();
            }
            if sent {
                events.emit(
                    json!({"event": "command", "hold": o.hold, "status": "sent", "target_system": tg,
                    "roi_body_m": o.roi, "setpoint_body_m": o.setpoint, "frame": "MAV_FRAME_BODY_OFFSET_NED"}),
                );
                pending.pop_front();
            } else {
                broken = true;
            }
        }
        if broken {
            events.emit(json!({"event": "mavlink", "link": address, "status": "lost"}));
            conn = None;
            continue;
        }
        if closed && pending.is_empty() {
            return;
        }
    }
}
