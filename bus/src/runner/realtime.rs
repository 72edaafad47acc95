//! The realtime loop: absolute deadlines, every message through its link at
//! the tick it was drained.

use super::*;

/// The realtime loop: tick k = cycle · period, absolute deadlines from the
/// rig's start time, every message through its link at the tick it was drained.
pub fn realtime<P, T>(
    ports: &mut P,
    bus: &Bus,
    task: &mut T,
    cfg: &RunConfig,
    control: &mut Control,
) -> Result<Finish, ProcessError>
where
    P: Ports,
    T: Task<Sample = P::Sample, Inputs = P::Inputs, Outputs = P::Outputs>,
{
    let start = control.wait_for_start(START_TIMEOUT)?;
    let period_ns = cfg.period_ticks * cfg.tick_ns();
    let mut lp = RtLoop::new(
        bus,
        P::KIND,
        cfg.args.session,
        start,
        period_ns,
        &cfg.timing,
    )?;
    // rt-<process>.json now, and the wake log (timing.wake_log) when the loop ends.
    lp.record_to(&cfg.args, P::KIND.name());
    ports.connect();
    let mut io = IoCounters::default();
    while !task.done() {
        let k = lp.begin() * cfg.period_ticks;
        control.poll();
        if control.stop_requested() {
            break;
        }
        let now = now_ns();
        let sample = task.sample(k, now);
        ports.publish_sample(&sample, &mut io);
        ports.receive(Arrival::Drained { wall_tick: k }, &mut io);
        let inputs = ports.inputs(k);
        // The step's stamp is when its inputs were taken: the "use" time the
        // link ages (`timing.links`) measure the consumed samples against.
        let used_ns = now_ns();
        if let Some(latency) = ports.e2e_latency_ns(&inputs, used_ns) {
            lp.stats_mut().record_e2e_latency_ns(latency);
        }
        let tick = ports.task_tick(k);
        cfg.slow_cycle_hook(P::KIND, tick);
        let out = task.step(tick, &inputs, used_ns);
        ports.publish(&out, lp.last_missed(), &mut io);
        io.rejected += std::mem::take(&mut control.rejected);
        lp.stats_mut().add_io(&std::mem::take(&mut io));
        let header = ports.header();
        if let OverrunAction::Halt { cycle } = lp.end(header) {
            lp.publish_report(header, true);
            return Ok(Finish::OverrunHalt {
                cycle,
                tick: header.tick,
            });
        }
    }
    lp.publish_report(ports.header(), true);
    Ok(Finish::Done)
}
