//! The bus side of each task: publishers, subscribers and inbound links of
//! the plant, the actuator and the ECU.

use super::*;

/// A publisher that numbers what it sends: `header.seq` is the count of
/// messages sent before (the sender's own count, `summary.trace.topics.*.sent`).
/// A failed send is counted in `io.send_failures` and takes no number, so a
/// gap in `seq` on the receiving side is always a lost sample.
pub struct CountedPublisher<T: std::fmt::Debug + Copy + ZeroCopySend + 'static> {
    publisher: TopicPublisher<T>,
    topic: &'static str,
    sent: u64,
}

impl<T: std::fmt::Debug + Copy + ZeroCopySend + HasHeader + 'static> CountedPublisher<T> {
    pub fn new<Tp: services::Topic<Payload = T>>(bus: &Bus) -> Result<Self, ProcessError> {
        Ok(CountedPublisher {
            publisher: bus.publisher::<Tp>()?,
            topic: Tp::SPEC.name,
            sent: 0,
        })
    }
    /// Real-time safe.
    #[inline]
    pub fn send(&mut self, mut v: T, io: &mut IoCounters) {
        v.header_mut().seq = self.sent as u32; // wraps after 2^32 messages (50 days at 1 kHz)
        if alloc_count::excluded(|| self.publisher.send_copy(v)).is_ok() {
            self.sent += 1;
        } else {
            io.send_failures += 1;
        }
    }
    fn update_connections(&self) {
        let _ = self.publisher.update_connections();
    }
    /// (topic name, messages sent).
    pub fn sent(&self) -> (&'static str, u64) {
        (self.topic, self.sent)
    }
}

/// Send a payload; a failed send is counted, never dropped silently.
/// iceoryx2's internal per-send allocation is kept out of our per-cycle
/// allocation count (see `bus::alloc_count`). Real-time safe.
#[inline]
pub fn send<T: std::fmt::Debug + Copy + ZeroCopySend + 'static>(
    p: &TopicPublisher<T>,
    v: T,
    io: &mut IoCounters,
) {
    if alloc_count::excluded(|| p.send_copy(v)).is_err() {
        io.send_failures += 1;
    }
}

#[inline]
pub(super) fn notify(n: &EventNotifier, id: EventId, io: &mut IoCounters) {
    if n.notify_with_custom_event_id(id).is_err() {
        io.send_failures += 1;
    }
}

/// Drain `sub` through [`drain_each`], counting rejects and receive failures.
#[inline]
fn drain<T>(sub: &TopicSubscriber<T>, session_id: u64, io: &mut IoCounters, f: impl FnMut(T))
where
    T: std::fmt::Debug + ZeroCopySend + Copy + Validate + 'static,
{
    match drain_each(sub, session_id, f) {
        Ok(d) => io.rejected += d.rejected,
        Err(_) => io.receive_failures += 1,
    }
}

/// The plant's ports: sensors and full state out; actuator state and ECU command in.
pub struct PlantPorts {
    session: u64,
    sensors_pub: CountedPublisher<Sensors>,
    state_pub: CountedPublisher<PlantState>,
    actuator_sub: TopicSubscriber<ActuatorState>,
    command_sub: TopicSubscriber<ClutchCommand>,
    inbound: PlantInbound,
    header: Header,
    sample_tick: u64,
    last_command_stamp_ns: u64,
    /// Tick of the newest actuator state received (before its link's faults).
    pub(super) newest_actuator_tick: Option<u64>,
}

impl Ports for PlantPorts {
    type Sample = Sensors;
    type Inputs = PlantIn;
    type Outputs = PlantOut;
    const KIND: ProcessKind = ProcessKind::Plant;
    const DONE_EVENT: Option<EventSpec> = None;

    fn open(bus: &Bus, cfg: &RunConfig) -> Result<Self, ProcessError> {
        Ok(PlantPorts {
            session: cfg.args.session,
            sensors_pub: CountedPublisher::new::<topic::PlantSensors>(bus)?,
            state_pub: CountedPublisher::new::<topic::PlantState>(bus)?,
            actuator_sub: bus.subscriber::<topic::ActuatorState>()?,
            command_sub: bus.subscriber::<topic::ControllerCommand>()?,
            inbound: PlantInbound::new(&cfg.topology(), &cfg.links, cfg.tick_s)
                .map_err(|e| cfg.args.spec_error(e))?,
            header: Header {
                session_id: cfg.args.session,
                ..Default::default()
            },
            sample_tick: 0,
            last_command_stamp_ns: 0,
            newest_actuator_tick: None,
        })
    }
    fn connect(&mut self) {
        self.sensors_pub.update_connections();
        self.state_pub.update_connections();
        let _ = self.actuator_sub.update_connections();
        let _ = self.command_sub.update_connections();
    }
    fn receive(&mut self, arrival: Arrival, io: &mut IoCounters) {
        let (inbound, newest) = (&mut self.inbound, &mut self.newest_actuator_tick);
        drain(&self.actuator_sub, self.session, io, |a| {
            *newest = Some(a.header.tick);
            inbound.actuator.accept(arrival, a)
        });
        drain(&self.command_sub, self.session, io, |c| {
            inbound.command.accept(arrival, c)
        });
    }
    fn inputs(&mut self, tick: u64) -> PlantIn {
        self.inbound.inputs(tick)
    }
    fn publish_sample(&mut self, sensors: &Sensors, io: &mut IoCounters) {
        self.sample_tick = sensors.header.tick;
        self.sensors_pub.send(*sensors, io);
    }
    fn task_tick(&self, _wall_tick: u64) -> u64 {
        self.sample_tick
    }
    fn publish(&mut self, out: &PlantOut, missed: bool, io: &mut IoCounters) {
        let mut state = out.state;
        state.overrun = missed as u32;
        self.state_pub.send(state, io);
        self.header = state.header;
    }
    fn header(&self) -> Header {
        self.header
    }
    fn sent(&self) -> Vec<(&'static str, u64)> {
        vec![self.sensors_pub.sent(), self.state_pub.sent()]
    }
    /// Plant sample → the clamp force answering it applied: once per new command.
    fn e2e_latency_ns(&mut self, inputs: &PlantIn, now_ns: u64) -> Option<u64> {
        let stamp = inputs.actuator?.value.command_stamp_ns;
        if stamp == 0 || stamp == self.last_command_stamp_ns {
            return None;
        }
        self.last_command_stamp_ns = stamp;
        Some(now_ns.saturating_sub(stamp))
    }
    fn run_lockstep<T>(
        &mut self,
        bus: &Bus,
        task: &mut T,
        cfg: &RunConfig,
        control: &mut Control,
        warnings: &mut Vec<String>,
    ) -> Result<Finish, ProcessError>
    where
        T: Task<Sample = Sensors, Inputs = PlantIn, Outputs = PlantOut>,
    {
        lockstep_leader(self, bus, task, cfg, control, warnings)
    }
}

/// The actuator's ports: ECU command and sensor headers in, actuator state out.
pub struct ActuatorPorts {
    session: u64,
    state_pub: CountedPublisher<ActuatorState>,
    sensors_sub: TopicSubscriber<Sensors>,
    command_sub: TopicSubscriber<ClutchCommand>,
    inbound: ActuatorInbound,
    header: Header,
    newest_tick: Option<u64>,
}

impl Ports for ActuatorPorts {
    type Sample = ();
    type Inputs = ActuatorIn;
    type Outputs = ActuatorState;
    const KIND: ProcessKind = ProcessKind::Actuator;
    const DONE_EVENT: Option<EventSpec> = Some(events::ACTUATOR_DONE);

    fn open(bus: &Bus, cfg: &RunConfig) -> Result<Self, ProcessError> {
        Ok(ActuatorPorts {
            session: cfg.args.session,
            state_pub: CountedPublisher::new::<topic::ActuatorState>(bus)?,
            sensors_sub: bus.subscriber::<topic::PlantSensors>()?,
            command_sub: bus.subscriber::<topic::ControllerCommand>()?,
            inbound: ActuatorInbound::new(
                &cfg.topology(),
                &cfg.links,
                cfg.tick_s,
                cfg.args.session,
            )
            .map_err(|e| cfg.args.spec_error(e))?,
            header: Header {
                session_id: cfg.args.session,
                ..Default::default()
            },
            newest_tick: None,
        })
    }
    fn connect(&mut self) {
        self.state_pub.update_connections();
        let _ = self.sensors_sub.update_connections();
        let _ = self.command_sub.update_connections();
    }
    fn receive(&mut self, arrival: Arrival, io: &mut IoCounters) {
        let (inbound, newest) = (&mut self.inbound, &mut self.newest_tick);
        drain(&self.sensors_sub, self.session, io, |s| {
            inbound.see_sensors(s.header);
            *newest = Some(s.header.tick);
        });
        drain(&self.command_sub, self.session, io, |c| {
            inbound.command.accept(arrival, c)
        });
    }
    fn inputs(&mut self, tick: u64) -> ActuatorIn {
        self.inbound.inputs(tick)
    }
    fn publish_sample(&mut self, _: &(), _: &mut IoCounters) {}
    fn newest_tick(&self) -> Option<u64> {
        self.newest_tick
    }
    fn publish(&mut self, out: &ActuatorState, missed: bool, io: &mut IoCounters) {
        let mut state = *out;
        state.overrun = missed as u32;
        self.state_pub.send(state, io);
        self.header = state.header;
    }
    fn header(&self) -> Header {
        self.header
    }
    fn sent(&self) -> Vec<(&'static str, u64)> {
        vec![self.state_pub.sent()]
    }
}

/// The ECU's ports: sensors in; clamp-force command and internals out.
pub struct ControllerPorts {
    session: u64,
    command_pub: CountedPublisher<ClutchCommand>,
    state_pub: CountedPublisher<ControllerState>,
    sensors_sub: TopicSubscriber<Sensors>,
    inbound: ControllerInbound,
    header: Header,
    newest_tick: Option<u64>,
    /// Tick of the sample the current step answers.
    step_tick: Option<u64>,
}

impl Ports for ControllerPorts {
    type Sample = ();
    type Inputs = ControllerIn;
    type Outputs = ControllerOut;
    const KIND: ProcessKind = ProcessKind::Controller;
    const DONE_EVENT: Option<EventSpec> = Some(events::CONTROLLER_DONE);
    const TICK_EVENT: EventSpec = events::CONTROLLER_TICK;

    fn open(bus: &Bus, cfg: &RunConfig) -> Result<Self, ProcessError> {
        Ok(ControllerPorts {
            session: cfg.args.session,
            command_pub: CountedPublisher::new::<topic::ControllerCommand>(bus)?,
            state_pub: CountedPublisher::new::<topic::ControllerState>(bus)?,
            sensors_sub: bus.subscriber::<topic::PlantSensors>()?,
            inbound: ControllerInbound::new(
                &cfg.topology(),
                &cfg.links,
                cfg.tick_s,
                cfg.args.session,
            )
            .map_err(|e| cfg.args.spec_error(e))?,
            header: Header {
                session_id: cfg.args.session,
                ..Default::default()
            },
            newest_tick: None,
            step_tick: None,
        })
    }
    fn connect(&mut self) {
        let _ = self.sensors_sub.update_connections();
        self.command_pub.update_connections();
        self.state_pub.update_connections();
    }
    fn receive(&mut self, arrival: Arrival, io: &mut IoCounters) {
        let (inbound, newest) = (&mut self.inbound, &mut self.newest_tick);
        drain(&self.sensors_sub, self.session, io, |s| {
            inbound.accept(arrival, s);
            *newest = Some(s.header.tick);
        });
    }
    fn inputs(&mut self, tick: u64) -> ControllerIn {
        let inputs = self.inbound.inputs(tick);
        self.step_tick = inputs.sensors.map(|d| d.value.header.tick);
        inputs
    }
    fn task_tick(&self, wall_tick: u64) -> u64 {
        self.step_tick.unwrap_or(wall_tick)
    }
    /// The ECU blocks on `controller_tick` in both modes: it is due on one
    /// tick in ten, and spinning through the other nine would take a core
    /// from the plant and the actuator (two cores here).
    fn lockstep_wait(_configured: LockstepWait) -> LockstepWait {
        LockstepWait::Event
    }
    fn publish_sample(&mut self, _: &(), _: &mut IoCounters) {}
    fn newest_tick(&self) -> Option<u64> {
        self.newest_tick
    }
    fn publish(&mut self, out: &ControllerOut, missed: bool, io: &mut IoCounters) {
        self.command_pub.send(out.command, io);
        if let Some(mut state) = out.state {
            state.overrun = missed as u32;
            self.state_pub.send(state, io);
        }
        self.header = out.command.header;
    }
    fn header(&self) -> Header {
        self.header
    }
    fn sent(&self) -> Vec<(&'static str, u64)> {
        vec![self.command_pub.sent(), self.state_pub.sent()]
    }
}
