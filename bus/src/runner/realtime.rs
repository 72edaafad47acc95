//! The realtime loop: absolute deadlines, every message through its link at
//! the tick it was drained.

use super::*;

/// The realtime transport: arrivals timed by the tick they were drained at,
/// outputs stamped with the wall clock, no waiting for peers.
struct Realtime<'a> {
    ep: &'a mut Endpoints,
    io: IoCounters,
    /// The previous cycle missed its deadline (trace marker).
    missed: bool,
}

impl Transport for Realtime<'_> {
    fn arrival(&self, k: u64) -> Arrival {
        Arrival::Drained { wall_tick: k }
    }
    // The step's stamp is when its inputs were taken: the "use" time the
    // link ages (`timing.links`) measure the consumed samples against.
    fn stamp_ns(&mut self) -> u64 {
        now_ns()
    }
    fn publish(&mut self, msg: &mut Message) {
        self.ep.publish(msg, self.missed, &mut self.io);
    }
    fn receive(&mut self, sink: &mut dyn FnMut(Message)) {
        self.ep.receive(&mut self.io, sink);
    }
}

/// The realtime loop: tick k = cycle · period, absolute deadlines from the
/// rig's start time, every message through its link at the tick it was drained.
pub fn realtime<P, A, C>(
    system: &mut System<P, A, C>,
    ep: &mut Endpoints,
    bus: &Bus,
    cfg: &RunConfig,
    control: &mut Control,
) -> Result<Finish, ProcessError>
where
    P: PlantSlot,
    A: ActuatorSlot,
    C: ControllerSlot,
{
    let kind = cfg.task;
    let period_ticks = system.topology().period_ticks(cfg.task);
    let start = control.wait_for_start(START_TIMEOUT)?;
    let period_ns = period_ticks * cfg.tick_ns();
    let mut lp = RtLoop::new(bus, kind, cfg.args.session, start, period_ns, &cfg.timing)?;
    // rt-<process>.json now, and the wake log (timing.wake_log) when the loop ends.
    lp.record_to(&cfg.args, kind.name());
    ep.connect();
    while !system.done() {
        let k = lp.begin() * period_ticks;
        control.poll();
        if control.stop_requested() {
            break;
        }
        cfg.slow_cycle_hook(kind, system.next_plant_tick());
        let mut rt = Realtime {
            ep,
            io: IoCounters::default(),
            missed: lp.last_missed(),
        };
        // Realtime never waits for a peer: every step runs.
        let report = system.step_tick(k, &mut rt).unwrap_or_default();
        let mut io = rt.io;
        if let Some(latency) = report.e2e_latency_ns {
            lp.stats_mut().record_e2e_latency_ns(latency);
        }
        io.rejected += std::mem::take(&mut control.rejected);
        lp.stats_mut().add_io(&io);
        let header = ep.header();
        if let OverrunAction::Halt { cycle } = lp.end(header) {
            lp.publish_report(header, true);
            return Ok(Finish::OverrunHalt {
                cycle,
                tick: header.tick,
            });
        }
    }
    lp.publish_report(ep.header(), true);
    Ok(Finish::Done)
}
